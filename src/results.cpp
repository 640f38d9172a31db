// Names of the run's enums as the results file, the CLI and the reader spell them
// (docs/results-format.md): the simulation layer's, beside results.hpp.
#include "wiresim/results.hpp"

namespace wiresim {

const char* to_string(EventKind kind) {
  switch (kind) {
    case EventKind::surface_crossing:
      return "surface_crossing";
    case EventKind::sliding_entry:
      return "sliding_entry";
    case EventKind::sliding_exit:
      return "sliding_exit";
    case EventKind::boundary_layer:
      return "boundary_layer";
    case EventKind::wire_push:
      return "wire_push";
    case EventKind::wire_pull:
      return "wire_pull";
    case EventKind::trolley_limit:
      return "trolley_limit";
    case EventKind::trolley_back:
      return "trolley_back";
    case EventKind::slack:
      return "slack";
    case EventKind::taut:
      return "taut";
    case EventKind::stop_arrive:
      return "stop_arrive";
    case EventKind::stop_leave:
      return "stop_leave";
    case EventKind::unrealisable:
      return "unrealisable";
  }
  return "unknown";
}

const char* to_string(RunStatus status) {
  switch (status) {
    case RunStatus::ok:
      return "ok";
    case RunStatus::solver_failure:
      return "solver_failure";
    case RunStatus::chattering:
      return "chattering";
    case RunStatus::pitch_guard:
      return "pitch_guard";
    case RunStatus::invalid:
      return "invalid";
    case RunStatus::plant_limit:
      return "plant_limit";
    case RunStatus::non_finite:
      return "non_finite";
  }
  return "unknown";
}

}  // namespace wiresim
