// What one simulation run produces: its summary (metrics, solver statistics, events,
// assumptions) and its time series. Written to HDF5 by results_file.hpp.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "wiresim/types.hpp"

namespace wiresim {

/// One recorded time series: `width` columns per sample, row-major in `data`.
struct Channel {
  std::string name;  ///< "q", "e", "s", "p_hat", ...
  std::string unit;  ///< "m, m, m, rad, rad, rad", ...
  std::string description;
  int width = 1;
  std::vector<double> data;
  std::size_t samples() const { return width > 0 ? data.size() / width : 0; }
};

enum class EventKind {
  surface_crossing,  ///< s_i changed sign (mode flipped without sliding)
  sliding_entry,     ///< component i started sliding
  sliding_exit,      ///< |sigma_eq,i| reached 1: component i left its surface
  boundary_layer,    ///< |s_i| crossed phi_i
  wire_push,         ///< wire i's signed tension went negative: it would have to push
  wire_pull,         ///< wire i pulls again
  trolley_limit,     ///< trolley i left its travel
  trolley_back,      ///< trolley i back within its travel
  // the elastic plant (MODEL.md §10)
  slack,         ///< wire i went slack (value: its stretch e_i)
  taut,          ///< wire i turned taut (value: its force f_i)
  stop_arrive,   ///< trolley i arrived at a rail end (value: lambda_i)
  stop_leave,    ///< trolley i left its rail end
  unrealisable,  ///< command i lay beyond the travel or along the rail (value: the unclamped
                 ///< lambda_i*, NaN when parallel)
};

const char* to_string(EventKind kind);

struct Event {
  double t = 0.0;
  EventKind kind = EventKind::surface_crossing;
  int index = 0;       ///< component (0-5) or wire (0-2), zero-based
  double value = 0.0;  ///< sigma_eq, signed tension, lambda, ... at the event
};

/// CVODE's counters (CVodeGetNum*), summed over every restart of the run.
struct SolverStatistics {
  long steps = 0;
  long rhs_evals = 0;  ///< including those for difference-quotient Jacobians
  long jac_evals = 0;
  long lin_setups = 0;
  long nonlin_iters = 0;
  long nonlin_conv_fails = 0;
  long err_test_fails = 0;
  long root_evals = 0;
  long restarts = 0;         ///< CVodeReInit calls (events and controller samples)
  long events = 0;           ///< mode changes (switching, sliding entry/exit, layer)
  long recorded_events = 0;  ///< everything in the event list (incl. wire/trolley)
  double last_step = 0.0;
};

/// Tracking metrics on the fixed 1 ms grid (MODEL.md, "Defaults and metrics").
struct TrackingMetrics {
  double rms_position_manoeuvre = 0.0;  ///< m, over [0, T_f]
  double max_position_manoeuvre = 0.0;
  double rms_position = 0.0;  ///< m, over [0, horizon]
  double max_position = 0.0;
  double final_position = 0.0;
  double rms_attitude_manoeuvre = 0.0;  ///< rad
  double max_attitude_manoeuvre = 0.0;
  double rms_attitude = 0.0;
  double max_attitude = 0.0;
  double final_attitude = 0.0;
};

/// Whether the assumptions the run rests on held (the proof, the hardware).
struct Assumptions {
  bool loads_within_bounds = true;  ///< true load parameters within p_bar_R +- P (robust only)
  double worst_bound_ratio = 0.0;   ///< max_j |p_j - p_bar_j| / P_j over the run
  bool wires_pulling = true;        ///< every commanded wire tension >= 0 at every instant
  double min_tension = 1e300;       ///< N, min signed tension (grid and located events)
  int min_tension_wire = 0;
  double min_tension_time = 0.0;
  bool trolleys_on_rails = true;
  Vec3 trolley_min = Vec3::Constant(1e300);
  Vec3 trolley_max = Vec3::Constant(-1e300);
  /// N, greatest tension of each wire over the run: the same quantity and instants as
  /// min_tension (output samples and restarts); the signed commanded tension on the ideal plant,
  /// the actual rope tension on the elastic plant. -1e300 while none was recorded (NaN in the
  /// finished summary).
  Vec3 max_tension = Vec3::Constant(-1e300);
  bool pitch_ok = true;            ///< |pitch| below the guard throughout
  double worst_condition = 0.0;    ///< max 1-norm condition number of B, ||B||_1 ||B^-1||_1
  bool projection_active = false;  ///< p_hat projection clipped some entry
  long projection_clips = 0;
};

/// plant_limit: the plant left its physical range (elastic plant: a winch wound its wire in to
/// kMinWireLength, MODEL.md §10; the message names the wire and the commanded tension).
/// non_finite: a quantity the run is judged by became NaN or infinite (a singular B from
/// parallel rails or coincident attachments, a pose out of numeric range; issue 10, defect 5):
/// the message names the quantity, its value and the time. Never "ok" with such a number.
enum class RunStatus {
  ok,
  solver_failure,
  chattering,
  pitch_guard,
  invalid,
  plant_limit,
  non_finite
};

const char* to_string(RunStatus status);

/// Per-wire and per-trolley figures of a run on the elastic plant (MODEL.md §10).
struct RigSummary {
  bool present = false;                                ///< the run was on the elastic plant
  std::array<double, 3> min_tension{}, max_tension{};  ///< actual tension, N
  std::array<double, 3> slack_time{};                  ///< s
  std::array<int, 3> slack_events{};
  std::array<double, 3> stop_time{};  ///< s at a rail end
  std::array<int, 3> arrivals{};
  std::array<int, 3> clipped_intervals{};  ///< tension command held at t_floor: entries
  std::array<double, 3> clipped_time{};    ///< and total time, s
  /// intervals with wire i's command unrealisable (T_i along its rail or lambda_i* beyond the
  /// travel, MODEL.md §10): entries into the `unrealisable` mode seen at observations
  std::array<int, 3> unrealisable_intervals{};
};

struct RunSummary {
  std::string id;
  RunStatus status = RunStatus::ok;
  std::string message;  ///< why it failed; empty when ok
  double t_end = 0.0;   ///< simulated time reached, s
  TrackingMetrics metrics;
  Assumptions assumptions;
  SolverStatistics stats;
  std::vector<double> sliding_time = std::vector<double>(6, 0.0);  ///< s per component
  double wall_time = 0.0;                                          ///< s
  std::vector<Event> events;  ///< at most RunOptions::max_recorded_events
  RigSummary rig;             ///< the elastic plant's figures (present only there)
};

/// The summary of a run that produced no figures: status `invalid` (the scenario could not
/// start, a Monte Carlo draw the loader refused, an executor's exception) with its reason, and
/// every figure NaN instead of the accumulators' starting values (min_tension 1e300, the
/// trolley extents +-1e300, max_tension -1e300, metrics 0): none was measured
/// (docs/results-format.md). Flags keep their defaults, counters are 0, t_end is 0.
RunSummary invalid_run_summary(const std::string& id, const std::string& message);

struct RunResult {
  RunSummary summary;
  std::vector<Channel> series;  ///< on the output grid
  const Channel* find(const std::string& name) const {
    for (const auto& c : series)
      if (c.name == name) return &c;
    return nullptr;
  }
};

}  // namespace wiresim
