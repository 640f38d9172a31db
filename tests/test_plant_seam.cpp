// The plant seam (plant.hpp): a plant with states, modes, witnesses, resets, stop times, a
// per-state tolerance, a channel and a report of its own runs through the simulator without
// touching the engine; the closed loop's witnesses and state layout; the wire monitor.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "wiresim/closed_loop.hpp"
#include "wiresim/observers.hpp"
#include "wiresim/simulator.hpp"
#include "wiresim/simulation.hpp"
#include "wiresim/study.hpp"

namespace wiresim {
namespace {

template <class To, class From>
PlantArgs<To> rebind(const PlantArgs<From>& a) {
  static const typename To::Input input{};
  static const typename To::Modes modes{};
  PlantArgs<To> b;
  b.t = a.t, b.y = a.y, b.layout = a.layout, b.ts = a.ts, b.load = a.load, b.frame = a.frame;
  b.command = a.command, b.u = a.u, b.held = a.held, b.input = &input, b.modes = &modes;
  return b;
}

// The ideal plant plus a clock x' = 1 - x that is reset to 0 wherever it rises through 1/2
// (x = 1 - exp(-(t - t_reset)): resets at k ln 2), a stop time at 0.25 s, a channel, a report.
class ClockPlant {
 public:
  static constexpr const char* kName = "clock";
  static constexpr int kStates = 1;
  static constexpr int kWitnesses = IdealPlant::kWitnesses + 1;
  static constexpr bool kFilippovSliding = true;
  static constexpr bool kCommandsInRhs = false;
  static constexpr bool kExactJacobian = false;
  struct Modes {
    int resets = 0;
  };
  struct Input {};
  struct Report {
    long grid = 0, restarts = 0, events = 0;
  };

  ClockPlant(const Scenario& s, std::vector<double>* resets, Report* report, bool* had_commands)
      : ideal_(s), resets_(resets), report_(report), had_commands_(had_commands) {}

  Input hold(const PlantArgs<ClockPlant>&, const Vec9&) const { return {}; }
  void initial_state(const PlantArgs<ClockPlant>& a, Modes&, double* yp) const {
    *had_commands_ = a.u != nullptr && a.u->allFinite() && a.u->norm() > 0;
    yp[0] = 0.0;
  }
  Vec6 wire_wrench(const PlantArgs<ClockPlant>& a) const {
    return ideal_.wire_wrench(rebind<IdealPlant>(a));
  }
  void derivatives(const PlantArgs<ClockPlant>& a, double* yp_dot) const {
    yp_dot[0] = 1.0 - a.plant_state()[0];
  }
  void declare_witnesses(const Modes& m, WitnessSet& ws) const {
    ideal_.declare_witnesses({}, ws);
    ws.add({"clock", WitnessKind::plant, WitnessAction::plant_mode, m.resets, +1});
  }
  void witness_values(const PlantArgs<ClockPlant>& a, double* g) const {
    ideal_.witness_values(rebind<IdealPlant>(a), g);
    g[IdealPlant::kWitnesses] = a.plant_state()[0] - 0.5;
  }
  bool on_witness(const PlantArgs<ClockPlant>& a, const Witness& w, int sign, Modes& m, double* yp,
                  EventLog&) const {
    EXPECT_EQ(w.kind, WitnessKind::plant);
    EXPECT_EQ(sign, +1);
    resets_->push_back(a.t);
    ++m.resets;
    yp[0] = 0.0;
    return true;
  }
  bool on_restart(const PlantArgs<ClockPlant>&, Modes&, double*, EventLog&) const { return false; }
  std::array<WireState, 3> wires(const PlantArgs<ClockPlant>& a) const {
    return ideal_.wires(rebind<IdealPlant>(a));
  }
  SurfaceDynamics surface_dynamics(const TrackingState& ts, const Vec6& nu, const Wrench& load,
                                   const ControlOutput& ctrl) const {
    return ideal_.surface_dynamics(ts, nu, load, ctrl);
  }
  int channels(const ChannelSpec*& specs) const {
    static constexpr ChannelSpec kClock[1] = {{"clock", "1", "the clock state x", 1}};
    specs = kClock;
    return 1;
  }
  void record(const PlantArgs<ClockPlant>& a, double* out) const { out[0] = a.plant_state()[0]; }
  void absolute_tolerances(double, double* yp) const { yp[0] = 1e-12; }
  void stop_times(double, std::vector<double>& t) const { t.push_back(0.25); }
  void observe(const PlantArgs<ClockPlant>&, Observation where, Report& r) const {
    if (where == Observation::grid) ++r.grid;
    if (where == Observation::restart) ++r.restarts;
    if (where == Observation::event) ++r.events;
  }
  void finish(const Report& r, RunSummary&) const { *report_ = r; }

 private:
  IdealPlant ideal_;
  std::vector<double>* resets_;
  Report* report_;
  bool* had_commands_;
};

Scenario short_adaptive_run() {
  Scenario s = paper_scenario();
  s.controller.kind = ControllerKind::adaptive;
  s.solver.horizon = 2.0;
  return s;
}

TEST(PlantSeam, PlantStatesModesResetsAndStopTimesRunThroughTheSimulator) {
  const Scenario s = short_adaptive_run();
  std::vector<double> resets;
  ClockPlant::Report report;
  bool had_commands = false;
  const RunResult r = simulate_on(s, ClockPlant(s, &resets, &report, &had_commands));
  ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
  EXPECT_TRUE(had_commands);  // the initial state saw the controller's first commands
  // Resets where 1 - exp(-(t - t_reset)) = 1/2: at ln 2 and 2 ln 2 (3 ln 2 > 2 s).
  ASSERT_EQ(resets.size(), 2u);
  EXPECT_NEAR(resets[0], std::log(2.0), 1e-6);
  EXPECT_NEAR(resets[1], 2 * std::log(2.0), 1e-6);
  // The adaptive law has no switching: the restarts are the two resets and the stop time.
  EXPECT_EQ(r.summary.stats.restarts, 3);
  // The clock channel follows its closed form between resets.
  const Channel* t = r.find("t");
  const Channel* x = r.find("clock");
  ASSERT_TRUE(t && x);
  ASSERT_EQ(t->samples(), x->samples());
  double worst = 0;
  for (std::size_t k = 0; k < t->samples(); ++k) {
    const double tk = t->data[k];
    double t0 = 0;
    for (double tr : resets)
      if (tr <= tk) t0 = tr;
    worst = std::max(worst, std::abs(x->data[k] - (1.0 - std::exp(-(tk - t0)))));
  }
  EXPECT_LT(worst, 1e-6);
  // The report saw every output sample, every restart (and t = 0) and both events.
  EXPECT_EQ(report.grid, static_cast<long>(t->samples()));
  EXPECT_EQ(report.restarts, r.summary.stats.restarts + 1);
  EXPECT_EQ(report.events, 2);
}

TEST(PlantSeam, PlantStatesThatDoNotFeedBackLeaveTheBodyAsOnTheIdealPlant) {
  // The clock does not act on the body: the tracking errors equal the ideal plant's up to the
  // integration error (different steps), far below the errors themselves (~1e-3 m).
  const Scenario s = short_adaptive_run();
  std::vector<double> resets;
  ClockPlant::Report report;
  bool had_commands = false;
  const RunResult clock = simulate_on(s, ClockPlant(s, &resets, &report, &had_commands));
  const RunResult ideal = simulate(s);
  ASSERT_EQ(ideal.summary.status, RunStatus::ok);
  EXPECT_GT(ideal.summary.metrics.max_position, 1e-4);
  EXPECT_NEAR(clock.summary.metrics.max_position, ideal.summary.metrics.max_position, 1e-6);
  EXPECT_NEAR(clock.summary.metrics.rms_attitude, ideal.summary.metrics.rms_attitude, 1e-6);
  EXPECT_NEAR(clock.summary.assumptions.min_tension, ideal.summary.assumptions.min_tension, 1e-3);
}

TEST(ClosedLoop, WitnessesCarryNameDirectionAndAction) {
  Scenario s = paper_scenario();
  s.controller.kind = ControllerKind::robust;
  ClosedLoop sys(s);
  auto ctx = sys.make_context();
  std::array<double, 32> y{};
  sys.initial_state(ctx, y.data());
  ModeChange ch[6];
  sys.decide_modes(ctx, 0.0, y.data(), 0, true, ch);
  ASSERT_EQ(ctx.modes.sliding, 0x3Fu);  // the paper's run slides from t = 0 (MODEL.md §7)
  WitnessSet ws;
  sys.declare_witnesses(ctx, ws);
  ASSERT_EQ(ws.size(), sys.witness_count());
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(ws[i].action, WitnessAction::decide_modes);
    EXPECT_EQ(ws[i].index, i);
    EXPECT_EQ(ws[i].direction, -1);  // sliding: 1 - |sigma_eq| falls to 0 at an exit
  }
  EXPECT_STREQ(ws[6].name, "tension 1");
  EXPECT_EQ(ws[6].kind, WitnessKind::wire_tension);
  EXPECT_EQ(ws[6].action, WitnessAction::report);
  EXPECT_EQ(ws[9].kind, WitnessKind::trolley_min);
  EXPECT_EQ(ws[12].kind, WitnessKind::trolley_max);
  const Witness& pitch = ws[sys.pitch_witness()];
  EXPECT_STREQ(pitch.name, "pitch guard");
  EXPECT_EQ(pitch.action, WitnessAction::stop);
  EXPECT_EQ(pitch.direction, -1);
  // Off the surfaces the direction is -sigma_i: a component at sigma = +1 is approached from
  // above (s falls through 0).
  ctx.modes.sliding = 0;
  ctx.modes.sigma << 1, -1, 1, -1, 1, -1;
  sys.declare_witnesses(ctx, ws);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(ws[i].direction, i % 2 == 0 ? -1 : 1);
}

TEST(ClosedLoop, StateLayoutSlicesTileTheStateVector) {
  Scenario s = paper_scenario();
  s.controller.kind = ControllerKind::adaptive;
  const ClosedLoop cont(s);
  const StateLayout& l = cont.layout();
  EXPECT_EQ(l.pose.offset, 0);
  EXPECT_EQ(l.twist.offset, l.pose.end());
  EXPECT_EQ(l.plant.offset, l.twist.end());
  EXPECT_EQ(l.plant.size, 0);
  EXPECT_EQ(l.estimates.offset, l.plant.end());
  EXPECT_EQ(l.estimates.size, cont.law().n_adapted);
  EXPECT_EQ(cont.state_size(), 12 + cont.law().n_adapted);
  // A sampled controller's estimates are discrete (in the context), not states.
  s.controller.realisation = SwitchRealisation::sampled;
  const ClosedLoop sampled(s);
  EXPECT_EQ(sampled.layout().estimates.size, 0);
  EXPECT_EQ(sampled.state_size(), 12);
}

std::array<WireState, 3> wires_with(double t0, double t1, double t2, double lam = 0.0) {
  std::array<WireState, 3> w;
  const double t[3] = {t0, t1, t2};
  for (int i = 0; i < 3; ++i) {
    w[i].signed_tension = t[i];
    w[i].tension = std::abs(t[i]);
    w[i].trolley = lam;
    w[i].length = 1.0;
  }
  return w;
}

TEST(WireMonitor, SignChangesAcrossRestartsAreEventsGridSamplesAreNot) {
  RunSummary sum;
  EventLog log(sum, 100);
  const Geometry g = paper_geometry();
  WireMonitor m(g, sum.assumptions, log);
  m.on_restart(0.0, wires_with(100, 200, 300));  // first look: nothing to compare with
  EXPECT_TRUE(sum.events.empty());
  m.on_sample(0.1, wires_with(100, -5, 300), 2.0);  // the grid: flags and extremes only
  EXPECT_TRUE(sum.events.empty());
  EXPECT_FALSE(sum.assumptions.wires_pulling);
  EXPECT_EQ(sum.assumptions.min_tension, -5);
  EXPECT_EQ(sum.assumptions.min_tension_wire, 1);
  EXPECT_EQ(sum.assumptions.worst_condition, 2.0);
  m.on_restart(0.2, wires_with(100, -7, 300, 20.0));  // wire 2 pushes; trolleys beyond 10 m
  // Wire by wire: trolley 1 leaves, wire 2 pushes, trolleys 2 and 3 leave.
  ASSERT_EQ(sum.events.size(), 4u);
  EXPECT_EQ(sum.events[0].kind, EventKind::trolley_limit);
  EXPECT_EQ(sum.events[0].index, 0);
  EXPECT_EQ(sum.events[0].value, 20.0);
  EXPECT_EQ(sum.events[1].kind, EventKind::wire_push);
  EXPECT_EQ(sum.events[1].index, 1);
  EXPECT_EQ(sum.events[1].value, -7);
  EXPECT_EQ(sum.events[2].kind, EventKind::trolley_limit);
  EXPECT_FALSE(sum.assumptions.trolleys_on_rails);
  EXPECT_EQ(sum.assumptions.trolley_max(0), 20.0);
  m.on_root(0.3, WitnessKind::wire_tension, 1, +1);  // located: pulls again
  EXPECT_EQ(sum.events.back().kind, EventKind::wire_pull);
  EXPECT_EQ(sum.events.back().t, 0.3);
  m.on_restart(0.4, wires_with(100, 50, 300, 20.0));  // already known to pull: no new event
  EXPECT_EQ(sum.events.size(), 5u);
  EXPECT_EQ(sum.stats.recorded_events, 5);
  // A root in the direction already known is a grazing witness seen twice: no event.
  m.on_root(0.5, WitnessKind::wire_tension, 1, +1);         // pulls already
  m.on_root(0.5, WitnessKind::trolley_max, 0, -1);          // outside its travel already
  EXPECT_EQ(sum.events.size(), 5u);
  m.on_root(0.6, WitnessKind::trolley_max, 0, +1);  // back within its travel: an event
  m.on_root(0.6, WitnessKind::trolley_max, 0, +1);  // ... once
  ASSERT_EQ(sum.events.size(), 6u);
  EXPECT_EQ(sum.events.back().kind, EventKind::trolley_back);
  m.on_root(0.7, WitnessKind::wire_tension, 1, -1);  // pushes: an event
  m.on_root(0.7, WitnessKind::wire_tension, 1, -1);  // ... once
  ASSERT_EQ(sum.events.size(), 7u);
  EXPECT_EQ(sum.events.back().kind, EventKind::wire_push);
  // A trolley that jumps from beyond one end to beyond the other in one step (a wire passing
  // parallel to its rail): both ends' roots at one instant, min first. It passed through its
  // travel: back at the end it left, then out at the other; the max root that follows is that
  // passage again; the later return through the min end is an event.
  const Rail& rail = g.rails[0];
  m.on_root(0.8, WitnessKind::trolley_max, 0, -1);  // out above
  ASSERT_EQ(sum.events.size(), 8u);
  m.on_root(0.9, WitnessKind::trolley_min, 0, -1);  // out below, from above
  m.on_root(0.9, WitnessKind::trolley_max, 0, +1);  // "back" through max: the same passage
  ASSERT_EQ(sum.events.size(), 10u);
  EXPECT_EQ(sum.events[8].kind, EventKind::trolley_back);
  EXPECT_EQ(sum.events[8].value, rail.travel_max);
  EXPECT_EQ(sum.events[9].kind, EventKind::trolley_limit);
  EXPECT_EQ(sum.events[9].value, rail.travel_min);
  m.on_root(1.0, WitnessKind::trolley_min, 0, +1);  // back through min: recorded
  ASSERT_EQ(sum.events.size(), 11u);
  EXPECT_EQ(sum.events.back().kind, EventKind::trolley_back);
  EXPECT_EQ(sum.events.back().value, rail.travel_min);
  // the other way (below to above, min first): back through min, then out above
  m.on_root(1.1, WitnessKind::trolley_min, 0, -1);
  m.on_root(1.2, WitnessKind::trolley_min, 0, +1);
  m.on_root(1.2, WitnessKind::trolley_max, 0, -1);
  ASSERT_EQ(sum.events.size(), 14u);
  EXPECT_EQ(sum.events[12].kind, EventKind::trolley_back);
  EXPECT_EQ(sum.events[13].kind, EventKind::trolley_limit);
  EXPECT_EQ(sum.events[13].value, rail.travel_max);
}

// The case that showed it: gait_sweep's run-00034 (robust boundary layer, trolley 3 leaving
// and re-entering its travel 14 times) under the 9 x 9 wire solve recorded one trolley_limit
// twice, 1.3e-13 s apart, with no trolley_back between. Under either wire solve each
// trolley's events now alternate, leaving first.
TEST(WireMonitor, GrazingTrolleyRootIsRecordedOnceUnderEitherWireSolve) {
  const Study study = load_study(std::string(WIRESIM_SOURCE_DIR) + "/studies/gait_sweep.toml");
  ASSERT_GT(study.runs.size(), 34u);
  for (const WireSolveKind kind : {WireSolveKind::full, WireSolveKind::reduced}) {
    Scenario s = study.runs[34].scenario;
    s.solver.wire_solve = kind;
    const RunResult r = simulate(s);
    ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
    std::array<int, 3> trolley_events{0, 0, 0};
    for (const Event& e : r.summary.events) {
      if (e.kind != EventKind::trolley_limit && e.kind != EventKind::trolley_back) continue;
      const bool limit = e.kind == EventKind::trolley_limit;
      EXPECT_EQ(limit, trolley_events[e.index] % 2 == 0)
          << "trolley " << e.index + 1 << ": " << (limit ? "limit" : "back") << " at t = " << e.t
          << " s follows another (" << (kind == WireSolveKind::full ? "full" : "reduced") << ")";
      ++trolley_events[e.index];
    }
    EXPECT_EQ(trolley_events[2], 28);  // 14 times out and back
  }
}

// The bounds check as it was written before it skipped the parameter vector: p_true from
// parameter_vector(layout, body, load.at(t)) at every grid point.
void reference_bounds(const ControlLaw& law, const Body& body, const Load& load, double t,
                      Assumptions& as) {
  if (law.n_robust == 0) return;
  const ParamVec p_true = parameter_vector(law.layout, body, load.at(t));
  for (int r = 0; r < law.n_robust; ++r) {
    const int j = law.robust[r];
    const double dev = std::abs(p_true(j) - law.nominal(j));
    const double ratio = law.bound(j) > 0 ? dev / law.bound(j) : (dev > 0 ? 1e300 : 0.0);
    as.worst_bound_ratio = std::max(as.worst_bound_ratio, ratio);
    if (dev > law.bound(j) * (1.0 + 1e-9) + 1e-9) as.loads_within_bounds = false;
  }
}

// BoundsMonitor reads each robust entry from the body or from one load component: the same
// worst ratio (bit for bit) and the same flag as the full parameter vector, at every point, for
// both layouts, every combination of robust groups, the gait, paper, harmonic and material
// loads (the last three with components the monitor takes once: Load::constant_components; the
// harmonic one with a -0.0 mean under a zero amplitude), bounds that hold and bounds that fail.
// The varying components come from the load's grid extremes in blocks of 1000 points shared
// through the process (observers.cpp): 3000 points cross two block edges, and the second
// scale of each load reads the blocks the first one made.
TEST(BoundsMonitor, SameRatioAndFlagAsTheFullParameterVector) {
  int checked = 0, failing = 0;
  for (const ParameterLayout layout : {ParameterLayout::paper18, ParameterLayout::minimal13}) {
    for (int groups = 0; groups < 16; ++groups) {
      for (const LoadModel model :
           {LoadModel::gait, LoadModel::paper, LoadModel::harmonic, LoadModel::material}) {
        for (const double scale : {1.0, 0.6}) {  // envelope bounds, then bounds too small
          Scenario s = paper_scenario();
          s.controller.kind = ControllerKind::robust;
          s.controller.layout = layout;
          for (int g = 0; g < 4; ++g) s.controller.robust_groups[g] = ((groups >> g) & 1) != 0;
          s.controller.bounds_source = RobustBoundsSource::envelope;
          s.controller.bound.mass = 0.5;
          s.controller.nominal.inertia = 0.3;
          s.controller.bound.inertia = 0.02;
          s.loads.model = model;
          s.loads.cadence = 1.7;
          if (model == LoadModel::harmonic) {
            s.loads.force_mean = Vec3(240.0, -0.0, 1000.0);
            s.loads.force_amplitude = Vec3(0.0, 0.0, 300.0);
            s.loads.torque_mean = Vec3(200.0, 20.0, -0.0);
            s.loads.torque_amplitude = Vec3(0.0, 30.0, 0.0);
            s.loads.frequency = 2.5;
          }
          const Load load(s.loads, walking_frame(s.reference.start, s.reference.goal));
          ControlLaw law = make_control_law(s, load);
          law.bound *= scale;
          Assumptions a, b;
          BoundsMonitor monitor(s, law, load, a, 1000.0);
          for (int k = 0; k <= 3000; ++k) {
            const double t = static_cast<double>(k) / 1000.0;
            monitor.on_grid(k);
            reference_bounds(law, s.body, load, t, b);
            ASSERT_EQ(std::memcmp(&a.worst_bound_ratio, &b.worst_bound_ratio, sizeof(double)), 0)
                << "layout " << static_cast<int>(layout) << ", groups " << groups << ", t " << t;
            ASSERT_EQ(a.loads_within_bounds, b.loads_within_bounds) << "t " << t;
          }
          ++checked;
          failing += a.loads_within_bounds ? 0 : 1;
        }
      }
    }
  }
  EXPECT_EQ(checked, 2 * 16 * 4 * 2);
  EXPECT_GT(failing, 0);        // some cases break their bounds
  EXPECT_LT(failing, checked);  // and some hold them
}

}  // namespace
}  // namespace wiresim
