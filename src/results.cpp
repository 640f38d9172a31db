// Names of the run's enums as the results file, the CLI and the reader spell them
// (docs/results-format.md): the simulation layer's, beside results.hpp.
#include "wiresim/results.hpp"

#include <limits>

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

RunSummary invalid_run_summary(const std::string& id, const std::string& message) {
  constexpr double kNone = std::numeric_limits<double>::quiet_NaN();
  RunSummary r;
  r.id = id;
  r.status = RunStatus::invalid;
  r.message = message;
  TrackingMetrics& m = r.metrics;
  for (double* v : {&m.rms_position_manoeuvre, &m.max_position_manoeuvre, &m.rms_position,
                    &m.max_position, &m.final_position, &m.rms_attitude_manoeuvre,
                    &m.max_attitude_manoeuvre, &m.rms_attitude, &m.max_attitude, &m.final_attitude})
    *v = kNone;
  Assumptions& a = r.assumptions;
  a.worst_bound_ratio = kNone;
  a.min_tension = kNone;
  a.min_tension_time = kNone;
  a.trolley_min.setConstant(kNone);
  a.trolley_max.setConstant(kNone);
  a.max_tension.setConstant(kNone);
  a.worst_condition = kNone;
  return r;
}

}  // namespace wiresim
