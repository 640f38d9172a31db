// The observers of a run, written once and fed by the simulator at every evaluation it makes
// outside the integrator: grid samples (the 1 ms metric grid and the output grid), restarts
// (mode changes, controller samples) and located events (witness roots).
// - EventLog: the run's event list.
// - MetricAccumulator: tracking metrics on the 1 ms grid (MODEL.md, "Defaults and metrics").
// - WireMonitor: the wire and trolley bookkeeping (signed tension, travel, cond(B); §4), the
//   only place that updates Assumptions' wire and trolley entries.
// - BoundsMonitor: the robust bounds |p_R,j - p_bar_R,j| <= P_j along the run (§6).
// - Recorder: the time series on the output grid.
// - SlidingClock, ChatteringGuard: sliding time per component and the chattering diagnostic (§7).
#pragma once

#include <array>
#include <deque>
#include <memory>
#include <string>
#include <vector>

#include "wiresim/controller.hpp"
#include "wiresim/evaluation.hpp"
#include "wiresim/event_log.hpp"
#include "wiresim/geometry.hpp"
#include "wiresim/plant.hpp"
#include "wiresim/results.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/witness.hpp"

namespace wiresim {

class MetricAccumulator {
 public:
  /// One point of the 1 ms grid: position and attitude error norms at t (T_f: manoeuvre end).
  void add(TrackingMetrics& m, double t, double tf, double pos, double att);
  void finish(TrackingMetrics& m) const;

 private:
  double sum_pos_m_ = 0, sum_att_m_ = 0, sum_pos_ = 0, sum_att_ = 0;
  long n_m_ = 0, n_ = 0;
};

/// Wires and trolleys (MODEL.md §4): a wire that would push and a trolley off its travel are
/// located as events by the plant's witnesses within a segment, and checked directly across
/// restarts (the commanded tensions jump there, between two integrations).
class WireMonitor {
 public:
  WireMonitor(const Geometry& geometry, Assumptions& assumptions, EventLog& events)
      : g_(geometry), as_(assumptions), events_(events) {}
  /// An output-grid sample: extremes and flags, no events.
  void on_sample(double t, const std::array<WireState, 3>& wires, double cond_b);
  /// After a restart (and at t = 0): sign changes and travel changes since the last look.
  void on_restart(double t, const std::array<WireState, 3>& wires);
  /// A located root of a wire or trolley witness; `sign` is CVODE's root direction
  /// (+1 rising, -1 falling).
  void on_root(double t, WitnessKind kind, int wire, int sign);

 private:
  void note_tension(double t, int wire, double tension);
  const Geometry& g_;
  Assumptions& as_;
  EventLog& events_;
  // Where trolley i is against its travel (below, within, above), or not known yet.
  static constexpr int kBelow = -1, kWithin = 0, kAbove = 1, kUnknown = 2;
  std::array<int, 3> wire_sign_{0, 0, 0};  // +1 pulling, -1 pushing, 0 not known yet
  std::array<int, 3> trolley_side_{kUnknown, kUnknown, kUnknown};
};

/// A block of kPoints metric-grid points of one load: per component (0..2 force, 3..5 torque)
/// and point i, the largest and smallest value over the block's points 0..i (a NaN is skipped;
/// -inf and +inf: none yet). Immutable once made; shared by the runs of a process with the same
/// load (observers.cpp).
struct LoadGridBlock {
  static constexpr long kPoints = 1000;
  std::array<std::array<double, kPoints>, 6> max, min;
};

/// The true load parameters within p_bar_R +- P at every grid point (the proof rests on it).
/// Each robust entry of p is either the body's (mass, inertia: constant, so the largest of
/// their ratios and whether one breaks its bound are formed once) or one component of the load
/// (parameter_vector copies it): a grid point reads the load's running extremes (LoadGridBlock)
/// only if some robust entry is one, forms no parameter vector, and reads each load entry's
/// component, nominal, bound and flag limit from the monitor's own arrays (the law's p_bar_R
/// and P are fixed for a run; set_gain changes neither). The same ratios and flags as
/// parameter_vector(layout, body, load.at(t)) entry by entry: the worst ratio is a maximum of
/// non-negative numbers (a NaN ratio is skipped by std::max wherever it comes), so the order
/// of the entries does not change it.
class BoundsMonitor {
 public:
  /// `grid_rate`: the metric grid's points per second (t_k = k / grid_rate).
  BoundsMonitor(const Scenario& s, const ControlLaw& law, const Load& load, Assumptions& as,
                double grid_rate);
  /// Grid point k = 0, 1, 2, ... in order: the worst ratio and the flag over points 0..k.
  void on_grid(long k);

 private:
  const Load& load_;
  Assumptions& as_;
  bool robust_ = false;
  /// Robust entries with one value along the run: the body's, and load components that
  /// Load::constant_components says never change (issue 11: not re-read on every grid point).
  bool fixed_entries_ = false;
  double fixed_ratio_ = 0.0;   ///< the largest ratio of those entries
  bool fixed_breaks_ = false;  ///< one of them breaks its bound
  int n_load_ = 0;             ///< robust entries that are varying load components
  /// Per load entry: the component (0..2 force, 3..5 torque), p_bar_j, P_j and the flag's
  /// limit P_j (1 + 1e-9) + 1e-9.
  std::array<int, 6> component_{};
  std::array<double, 6> nominal_{}, bound_{}, limit_{};
  /// The varying components' extremes (issue 11): the largest |p_j - p_bar_j| over points
  /// 0..k is that of the component's largest or smallest value there (subtraction is
  /// monotone), so the grid's extremes serve every run of the same load and bounds alike,
  /// with the same bits as reading the load on every point.
  double grid_rate_ = 1000.0;
  long block_index_ = -1;
  std::shared_ptr<const LoadGridBlock> block_;
  std::array<double, 6> max_before_{}, min_before_{};  ///< over the blocks before block_
  std::array<double, 6> last_hi_{}, last_lo_{};        ///< per entry, at the last point
};

/// "N, N, N" for ("N", 3): a channel's `unit` attribute, one unit per column (format 3).
std::string repeated_unit(const std::string& unit, int width);
/// The units of a layout's parameters in its order, comma-separated: "kg, N, kg, N, ..." for
/// paper18 (mass kg, force N, torque N m, inertia kg m^2; regressor.hpp).
std::string parameter_units(ParameterLayout layout);

/// The time series on the output grid, for the channels output.channels selects.
class Recorder {
 public:
  /// `enabled` false: nothing is recorded (summary-only runs). `plant_specs`: the plant's
  /// extra channels (plant.hpp), recorded after the standard ones.
  Recorder(const Scenario& s, const ControlLaw& law, std::size_t samples, bool enabled,
           const ChannelSpec* plant_specs, int n_plant);
  bool enabled() const { return enabled_; }
  bool wants_parameters() const { return c_p_ >= 0; }
  /// Scratch space for the plant's channel values of one sample (in order, concatenated).
  double* plant_scratch() { return plant_values_.data(); }
  int plant_channels() const { return n_plant_; }
  void record(double t, const Eigen::Map<const Vec6>& q, const Evaluation& ev,
              const ParamVec* p_used, const Vec3& tension, const Vec3& trolley, const Vec3& length,
              double cond_b);
  std::vector<Channel> take() { return std::move(channels_); }

 private:
  int add(const char* name, std::string unit, const char* desc, int width, std::size_t n);
  bool enabled_;
  std::vector<Channel> channels_;
  int c_t_ = -1, c_q_ = -1, c_qd_ = -1, c_e_ = -1, c_s_ = -1, c_p_ = -1, c_u_ = -1, c_ten_ = -1,
      c_lam_ = -1, c_len_ = -1, c_sig_ = -1, c_k_ = -1, c_cond_ = -1;
  int first_plant_ = -1, n_plant_ = 0;
  std::vector<int> plant_offset_;
  std::vector<double> plant_values_;
};

/// Time each component spends sliding (RunSummary::sliding_time).
class SlidingClock {
 public:
  explicit SlidingClock(std::vector<double>& sliding_time) : time_(sliding_time) {}
  void account(unsigned before, unsigned after, double t);

 private:
  std::vector<double>& time_;
  std::array<double, 6> since_{};
};

/// The chattering diagnostic (MODEL.md §7): restarts at one instant and events in a sliding
/// window. check() returns a message when the run must end (empty otherwise).
class ChatteringGuard {
 public:
  explicit ChatteringGuard(const SolverSpec& solver) : solver_(solver) {}
  void note(double t, int component) { recent_.emplace_back(t, component); }
  /// After the mode changes at t: true if the run chatters; `message` says where.
  bool check(double t, std::string& message);

 private:
  const SolverSpec& solver_;
  std::deque<std::pair<double, int>> recent_;  // (time, component) of mode changes
  double last_event_t_ = -1.0;
  int events_here_ = 0;
};

}  // namespace wiresim
