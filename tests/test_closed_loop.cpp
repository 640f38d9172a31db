// Closed-loop laws of MODEL.md §6-§7 on the CVODE hybrid integrator.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "wiresim/controller.hpp"
#include "wiresim/dynamics.hpp"
#include "wiresim/regressor.hpp"
#include "wiresim/rotation.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/simulation.hpp"

namespace wiresim {
namespace {

// A constant load: the paper's mean values, held (table with two equal rows).
void constant_loads(Scenario& s) {
  s.loads.model = LoadModel::table;
  s.loads.table = {{0.0, Vec3(25, 0, 1050), Vec3(25, 0, 0)},
                   {100.0, Vec3(25, 0, 1050), Vec3(25, 0, 0)}};
}

Scenario paper(ControllerKind kind, SwitchRealisation r = SwitchRealisation::filippov) {
  Scenario s = paper_scenario();
  s.controller.kind = kind;
  s.controller.realisation = r;
  return s;
}

const Channel& channel(const RunResult& r, const char* name) {
  const Channel* c = r.find(name);
  if (!c) throw std::runtime_error(std::string("no channel ") + name);
  return *c;
}

Eigen::Map<const Vec6> row6(const Channel& c, std::size_t k) {
  return Eigen::Map<const Vec6>(c.data.data() + 6 * k);
}

int count_events(const RunSummary& s, EventKind kind, int index) {
  int n = 0;
  for (const auto& e : s.events)
    if (e.kind == kind && e.index == index) ++n;
  return n;
}

TEST(ClosedLoop, TrueParametersTrackAtIntegrationTolerance) {
  // p_hat(0) = p, constant loads, no robust term: w = M nu_r' + C nu_r + G - K_D s, and with
  // s(0) = 0 the error stays at the level the integrator allows.
  Scenario s = paper(ControllerKind::adaptive);
  constant_loads(s);
  s.controller.initial_estimate = {s.body.mass, Vec3(25, 0, 1050), Vec3(25, 0, 0), 1.0};
  const RunResult r = simulate(s);
  ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
  EXPECT_LT(r.summary.metrics.max_position, 1e-6);
  EXPECT_LT(r.summary.metrics.max_attitude, 1e-6);
  // and the same run with the paper's 8 kg / 50 % estimates is visibly worse: the test can fail
  Scenario w = s;
  w.controller.initial_estimate = ControllerSpec{}.initial_estimate;
  const RunResult rw = simulate(w);
  EXPECT_GT(rw.summary.metrics.max_position, 100 * r.summary.metrics.max_position);
}

// The robust gain k_i = eta_i + sum_r |Y_i,j_r|_eps P_j_r, summed in the order of r, from the
// regressor itself, bit for bit: control_output takes |.|_eps of the entries that are exactly 0
// or -1 (most of Y's) as two numbers computed once, which must be the same bits.
TEST(ControlLaw, RobustGainIsTheOrderedSumOfSmoothedRegressorEntries) {
  for (const ParameterLayout layout : {ParameterLayout::paper18, ParameterLayout::minimal13})
    for (const double eps : {1e-3, 0.0, 0.7}) {
      Scenario s = paper_scenario();
      s.controller.kind = ControllerKind::robust;
      s.controller.layout = layout;
      s.controller.gain_smoothing = eps;
      const Load load(s.loads, walking_frame(s.reference.start, s.reference.goal));
      const ControlLaw law = make_control_law(s, load);
      ASSERT_GT(law.n_robust, 0);
      ParamVec p(law.n_adapted);
      for (int a = 0; a < law.n_adapted; ++a) p(a) = law.initial(law.adapted[a]);
      int trivial = 0;
      for (int trial = 0; trial < 50; ++trial) {
        const double t = 0.17 * trial;
        Vec6 q = s.reference.start, nu;
        for (int i = 0; i < 6; ++i) {
          q(i) += 0.1 * std::sin(1.3 * trial + i);
          nu(i) = 0.5 * std::cos(0.7 * trial + 2 * i);
        }
        const TrackingState ts = tracking_state(s.reference, law.lambda, t, q, nu);
        const ControlOutput out = control_output(law, ts, nu.tail<3>(), p);
        const Regressor y = regressor(law.layout, ts.rotation, nu.tail<3>(), ts.nu_r, ts.nu_r_dot);
        Vec6 k = law.eta;
        for (int r = 0; r < law.n_robust; ++r) {
          const int j = law.robust[r];
          for (int i = 0; i < 6; ++i) {
            k(i) += smooth_abs(y(i, j), eps) * law.bound(j);
            if (y(i, j) == 0.0 || std::abs(y(i, j)) == 1.0) ++trivial;
          }
        }
        for (int i = 0; i < 6; ++i) EXPECT_EQ(out.k(i), k(i)) << "row " << i << " trial " << trial;
      }
      EXPECT_GT(trivial, 50 * 6 * law.n_robust / 2);  // the shortcut is taken, mostly
    }
}

// V = 1/2 s^T M s + 1/2 p~^T Gamma p~ along an adaptive run with constant loads.
struct Lyapunov {
  std::vector<double> t, v, dissipation;  // dissipation = s^T K_D s
};

Lyapunov lyapunov(const Scenario& s, const RunResult& r) {
  const Load load(s.loads, walking_frame(s.reference.start, s.reference.goal));
  const ControlLaw law = make_control_law(s, load);
  const ParamVec p_true = parameter_vector(law.layout, s.body, load.at(0.0));
  const Channel &t = channel(r, "t"), &q = channel(r, "q"), &sv = channel(r, "s"),
                &p = channel(r, "p_hat");
  Lyapunov out;
  for (std::size_t k = 0; k < t.samples(); ++k) {
    const Vec6 sk = row6(sv, k);
    const Mat6 m = mass_matrix(s.body, rotation_matrix(row6(q, k).tail<3>()));
    double v = 0.5 * sk.dot(m * sk);
    for (int a = 0; a < law.n_adapted; ++a) {
      const int j = law.adapted[a];
      const double pt = p.data[k * p.width + j] - p_true(j);
      v += 0.5 * pt * pt / law.rate(j);
    }
    out.t.push_back(t.data[k]);
    out.v.push_back(v);
    out.dissipation.push_back(sk.dot(law.kd.cwiseProduct(sk)));
  }
  return out;
}

TEST(ClosedLoop, AdaptiveLyapunovFunctionNeverIncreasesAndBalancesDissipation) {
  // dV/dt = -s^T K_D s (MODEL.md §6): V(t) - V(0) + int_0^t s^T K_D s = 0 up to integration
  // error, and V never increases.
  Scenario s = paper(ControllerKind::adaptive);
  constant_loads(s);
  s.output.interval = 0.001;
  s.solver.rtol = 1e-9;
  s.solver.atol = 1e-12;
  const RunResult r = simulate(s);
  ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
  const Lyapunov l = lyapunov(s, r);
  const double v0 = l.v.front();
  ASSERT_GT(v0, 1e-3);  // §9's estimates are far from the truth
  // Simpson's rule over pairs of 1 ms intervals (the trapezoid's own error, ~(dt/tau)^2 with
  // tau = m / K_D = 5 ms, would swamp the balance being tested).
  double integral = 0.0, worst_balance = 0.0, worst_rise = 0.0;
  for (std::size_t k = 1; k < l.t.size(); ++k)
    worst_rise = std::max(worst_rise, l.v[k] - l.v[k - 1]);
  for (std::size_t k = 2; k < l.t.size(); k += 2) {
    const double h = 0.5 * (l.t[k] - l.t[k - 2]);
    integral += h / 3.0 * (l.dissipation[k - 2] + 4.0 * l.dissipation[k - 1] + l.dissipation[k]);
    worst_balance = std::max(worst_balance, std::abs(l.v[k] - v0 + integral));
  }
  EXPECT_LT(worst_rise, 1e-6 * v0);
  EXPECT_LT(worst_balance, 1e-4 * v0);
  EXPECT_GT(integral, 0.01 * v0);  // the dissipation is not negligible: the balance means something
}

TEST(ClosedLoop, PaperRobustRunSlidesFromTheStartWithoutFurtherEvents) {
  // s(0) = 0: every component is decided at t = 0 and slides; none leaves (MODEL.md §7).
  const RunResult r = simulate(paper(ControllerKind::robust));
  ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
  EXPECT_EQ(r.summary.stats.events, 0);
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(count_events(r.summary, EventKind::sliding_entry, i), 1) << "component " << i;
    EXPECT_NEAR(r.summary.sliding_time[i], 10.0, 1e-9);
  }
  EXPECT_LT(r.summary.metrics.max_position, 1e-5);
  EXPECT_TRUE(r.summary.assumptions.loads_within_bounds);
}

TEST(ClosedLoop, PerturbedStartReachesEverySurfaceInFiniteTimeThenSlides) {
  Scenario s = paper(ControllerKind::robust);
  s.initial.pose_offset << 0.02, -0.01, 0.015, 0.01, -0.02, 0.03;
  const RunResult r = simulate(s);
  ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
  for (int i = 0; i < 6; ++i) {
    double entry = -1.0;
    for (const auto& e : r.summary.events)
      if (e.kind == EventKind::sliding_entry && e.index == i) entry = e.t;
    EXPECT_EQ(count_events(r.summary, EventKind::sliding_entry, i), 1) << "component " << i;
    EXPECT_EQ(count_events(r.summary, EventKind::sliding_exit, i), 0) << "component " << i;
    EXPECT_GT(entry, 0.0) << "component " << i;
    EXPECT_LT(entry, 1.0) << "component " << i;
    EXPECT_NEAR(r.summary.sliding_time[i], 10.0 - entry, 1e-9);
  }
  EXPECT_LT(r.summary.metrics.final_position, 1e-5);
}

TEST(ClosedLoop, TightBoundLeavesAndReentersSlidingOncePerLoadPeriod) {
  // f_dz = 1050 + 350 sin(pi t) (period 2 s). With P_fz = 315 N the z component's equivalent
  // control 19.62 + 350 sin(pi t) (the mass error (m_bar - m)(-g) adds 19.62 N) exceeds
  // k_z = 3 g + 315 + 5 only near the positive peaks, t = 0.5 + 2n: one exit and one re-entry
  // per period, and no other component moves.
  Scenario s = paper(ControllerKind::robust);
  s.controller.bound.force.z() = 315.0;
  const RunResult r = simulate(s);
  ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
  EXPECT_FALSE(r.summary.assumptions.loads_within_bounds);
  std::vector<double> exits, entries;
  for (const auto& e : r.summary.events) {
    if (e.index != 2) {
      EXPECT_NE(e.kind, EventKind::sliding_exit) << "component " << e.index << " at " << e.t;
      continue;
    }
    if (e.kind == EventKind::sliding_exit) exits.push_back(e.t);
    if (e.kind == EventKind::sliding_entry && e.t > 0.0) entries.push_back(e.t);
  }
  ASSERT_EQ(exits.size(), 5u);
  ASSERT_EQ(entries.size(), 5u);
  const double kz = std::sqrt(9.81 * 9.81 + 1e-6) * 3.0 + std::sqrt(1.0 + 1e-6) * 315.0 + 5.0;
  const double t_exit = std::asin((kz - 19.62) / 350.0) / std::numbers::pi;
  for (int n = 0; n < 5; ++n) {
    EXPECT_NEAR(exits[n], t_exit + 2.0 * n, 2e-3) << "exit " << n;
    EXPECT_GT(entries[n], exits[n]);
    EXPECT_LT(entries[n], exits[n] + 1.0);  // back before the load's trough
    if (n > 0) {
      EXPECT_NEAR(entries[n] - entries[n - 1], 2.0, 2e-3);
    }
  }
  EXPECT_EQ(r.summary.stats.events, 10);
}

TEST(ClosedLoop, BoundaryLayerIsInvariantOnceReached) {
  Scenario s = paper(ControllerKind::robust, SwitchRealisation::boundary_layer);
  s.initial.pose_offset << 0.02, -0.01, 0.015, 0.01, -0.02, 0.03;
  s.output.interval = 0.001;
  const RunResult r = simulate(s);
  ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
  const Channel& sv = channel(r, "s");
  for (int i = 0; i < 6; ++i) {
    const double phi = s.controller.boundary_layer(i);
    std::size_t k0 = sv.samples();
    for (std::size_t k = 0; k < sv.samples(); ++k)
      if (std::abs(row6(sv, k)(i)) <= phi) {
        k0 = k;
        break;
      }
    ASSERT_LT(k0, sv.samples()) << "component " << i << " never reached its layer";
    double worst = 0.0;
    for (std::size_t k = k0; k < sv.samples(); ++k)
      worst = std::max(worst, std::abs(row6(sv, k)(i)));
    EXPECT_LE(worst, phi * (1.0 + 1e-6)) << "component " << i;
  }
}

struct ConvergenceCase {
  const char* name;
  ControllerKind kind;
  SwitchRealisation realisation;
  IntegratorMethod method = IntegratorMethod::automatic;
};

// Max |q - q_ref| over the output grid: a run at `rtol` (atol = 1e-3 rtol) against `ref`.
double max_error(const Scenario& s, double rtol, const std::vector<double>& ref) {
  Scenario t = s;
  t.solver.rtol = rtol;
  t.solver.atol = rtol * 1e-3;
  const RunResult r = simulate(t);
  EXPECT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
  const Channel& q = channel(r, "q");
  EXPECT_EQ(q.data.size(), ref.size());
  double e = 0;
  for (std::size_t k = 0; k < std::min(ref.size(), q.data.size()); ++k)
    e = std::max(e, std::abs(q.data[k] - ref[k]));
  return e;
}

class Convergence : public ::testing::TestWithParam<ConvergenceCase> {};

TEST_P(Convergence, ErrorAgainstTightSolutionFallsWithTolerance) {
  const ConvergenceCase c = GetParam();
  Scenario s = paper(c.kind, c.realisation);
  s.solver.method = c.method;
  s.initial.pose_offset << 0.01, 0.0, -0.01, 0.0, 0.01, 0.0;
  s.solver.horizon = 3.0;
  s.output.interval = 0.01;
  auto trajectory = [&](double rtol) {
    Scenario t = s;
    t.solver.rtol = rtol;
    t.solver.atol = rtol * 1e-3;
    const RunResult r = simulate(t);
    EXPECT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
    const Channel& q = channel(r, "q");
    return std::vector<double>(q.data.begin(), q.data.end());
  };
  const std::vector<double> ref = trajectory(1e-11);
  std::vector<double> errors;
  for (double rtol : {1e-4, 1e-6, 1e-8}) {
    const std::vector<double> q = trajectory(rtol);
    ASSERT_EQ(q.size(), ref.size());
    double e = 0;
    for (std::size_t k = 0; k < q.size(); ++k) e = std::max(e, std::abs(q[k] - ref[k]));
    errors.push_back(e);
  }
  // Each two decades of tolerance buy at least one decade of accuracy.
  EXPECT_LT(errors[1], 0.1 * errors[0]) << errors[0] << " " << errors[1];
  EXPECT_LT(errors[2], 0.1 * errors[1]) << errors[1] << " " << errors[2];
}

INSTANTIATE_TEST_SUITE_P(EveryRealisation, Convergence,
                         ::testing::Values(ConvergenceCase{"adaptive", ControllerKind::adaptive,
                                                           SwitchRealisation::filippov},
                                           ConvergenceCase{"filippov", ControllerKind::robust,
                                                           SwitchRealisation::filippov},
                                           ConvergenceCase{"boundary_layer", ControllerKind::robust,
                                                           SwitchRealisation::boundary_layer},
                                           ConvergenceCase{"sampled_bdf", ControllerKind::robust,
                                                           SwitchRealisation::sampled,
                                                           IntegratorMethod::bdf}),
                         [](const auto& info) { return std::string(info.param.name); });

TEST(ClosedLoop, PushingWireIsReportedWithTimeAndWire) {
  // An upward load growing past the body's weight: from some instant the commanded tensions
  // need a pushing wire; the run reports the event (time and wire) and the assumption.
  Scenario s = paper(ControllerKind::adaptive);
  s.loads.model = LoadModel::table;
  s.loads.table = {{0.0, Vec3(0, 0, 0), Vec3::Zero()}, {10.0, Vec3(0, 0, -400.0), Vec3::Zero()}};
  s.controller.initial_estimate = {s.body.mass, Vec3::Zero(), Vec3::Zero(), 1.0};
  const RunResult r = simulate(s);
  ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
  EXPECT_FALSE(r.summary.assumptions.wires_pulling);
  EXPECT_LT(r.summary.assumptions.min_tension, 0.0);
  const Event* push = nullptr;
  for (const auto& e : r.summary.events)
    if (e.kind == EventKind::wire_push) {
      push = &e;
      break;
    }
  ASSERT_NE(push, nullptr);
  EXPECT_GT(push->t, 0.5);
  EXPECT_LT(push->t, 10.0);
  EXPECT_GE(push->index, 0);
  EXPECT_LE(push->index, 2);
  // The located time agrees with the recorded tension of that wire changing sign.
  const Channel &t = channel(r, "t"), &ten = channel(r, "tension");
  std::size_t k = 0;
  while (k < t.samples() && ten.data[3 * k + push->index] >= 0) ++k;
  ASSERT_LT(k, t.samples());
  EXPECT_NEAR(push->t, t.data[k], s.output.interval + 1e-9);
}

TEST(ClosedLoop, SampledTensionJumpsToPushingAreRecordedAtTheSample) {
  // The held tensions jump at samples, where no root can see a sign change: the engine checks
  // after every restart. The paper's 1 kHz robust run pushes (docs/verdict.md).
  Scenario s = paper(ControllerKind::robust, SwitchRealisation::sampled);
  s.solver.horizon = 4.0;
  const RunResult r = simulate(s);
  ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
  EXPECT_FALSE(r.summary.assumptions.wires_pulling);
  int pushes = 0;
  for (const auto& e : r.summary.events)
    if (e.kind == EventKind::wire_push) {
      ++pushes;
      // at a sample instant t_k = k / 1000
      EXPECT_NEAR(e.t * 1000.0, std::round(e.t * 1000.0), 1e-6) << e.t;
    }
  EXPECT_GT(pushes, 0);
  // The reported minimum is at least as low as anything on the stored grid.
  const Channel& ten = channel(r, "tension");
  double grid_min = 1e300;
  for (double v : ten.data) grid_min = std::min(grid_min, v);
  EXPECT_LE(r.summary.assumptions.min_tension, grid_min);
  EXPECT_LT(r.summary.assumptions.min_tension, 0.0);
}

TEST(ClosedLoop, PlainSwitchingChattersAndTheRunSaysWhere) {
  Scenario s = paper(ControllerKind::robust);
  s.solver.sliding = false;
  const RunResult r = simulate(s);
  EXPECT_EQ(r.summary.status, RunStatus::chattering);
  EXPECT_NE(r.summary.message.find("surface s_"), std::string::npos) << r.summary.message;
  EXPECT_LT(r.summary.t_end, 1.0);
}

TEST(ClosedLoop, SolverFailureNamesTheFlagAndTheTime) {
  Scenario s = paper(ControllerKind::adaptive);
  s.solver.max_steps = 20;
  const RunResult r = simulate(s);
  EXPECT_EQ(r.summary.status, RunStatus::solver_failure);
  EXPECT_NE(r.summary.message.find("CV_TOO_MUCH_WORK"), std::string::npos) << r.summary.message;
  EXPECT_GT(r.summary.t_end, 0.0);
  EXPECT_LT(r.summary.t_end, 1e-3);
  // what was computed before the failure is kept
  EXPECT_GT(r.summary.stats.steps, 0);
  EXPECT_EQ(channel(r, "t").samples(), 1u);
}

TEST(SwitchingLcp, DecoupledComponentsClampOrSlide) {
  // A = diag(2): sigma = a / 2 inside [-1, 1], else clamped with the sign of a.
  const Mat6 a_matrix = 2.0 * Mat6::Identity();
  Vec6 a;
  a << 1.0, -1.0, 3.0, -5.0, 0.0, 1.9;
  Vec6 sigma = Vec6::Zero();
  const unsigned set = solve_switching_lcp(a_matrix, a, 0x3F, sigma);
  EXPECT_EQ(set, 0b110011u);
  EXPECT_NEAR(sigma(0), 0.5, 1e-15);
  EXPECT_NEAR(sigma(1), -0.5, 1e-15);
  EXPECT_EQ(sigma(2), 1.0);
  EXPECT_EQ(sigma(3), -1.0);
  EXPECT_NEAR(sigma(5), 0.95, 1e-15);
}

TEST(SwitchingLcp, CoupledBlockSolutionSatisfiesComplementarity) {
  Mat6 a_matrix = Mat6::Identity();
  Mat3 j;
  j << 2.0, 0.5, 0.2, 0.5, 1.5, 0.3, 0.2, 0.3, 1.0;  // SPD: J^{-1} K is a P-matrix
  a_matrix.bottomRightCorner<3, 3>() = j.inverse() * Vec3(3, 2, 1).asDiagonal();
  Vec6 a;
  a << 0, 0, 0, 2.5, -0.4, 0.3;
  Vec6 sigma = Vec6::Zero();
  const unsigned set = solve_switching_lcp(a_matrix, a, 0x38, sigma);
  const Vec6 d = a - a_matrix * sigma;
  for (int i = 3; i < 6; ++i) {
    if (set & (1u << i)) {
      EXPECT_LT(std::abs(sigma(i)), 1.0);
      EXPECT_NEAR(d(i), 0.0, 1e-12);
    } else {
      EXPECT_EQ(std::abs(sigma(i)), 1.0);
      EXPECT_GE(sigma(i) * d(i), -1e-12);
    }
  }
  EXPECT_NE(set, 0x38u);  // this a is large enough that some component clamps
}

// The sampled realisation's default integrator (ERK reset at every sample, issue 11) is at
// least as accurate as CVODE BDF at every tolerance, against the same tight reference (BDF at
// rtol 1e-11): the fast path costs no accuracy. (Its error does not fall with the tolerance as
// BDF's does: Dormand-Prince accepts the whole 1 ms segment as one step at every rtol here, so
// its error is already below what rtol 1e-8 asks for at rtol 1e-4.)
TEST(SampledErk, AtLeastAsAccurateAsBdfAtEveryTolerance) {
  Scenario s = paper(ControllerKind::robust, SwitchRealisation::sampled);
  s.initial.pose_offset << 0.01, 0.0, -0.01, 0.0, 0.01, 0.0;
  s.solver.horizon = 3.0;
  s.output.interval = 0.01;
  Scenario bdf = s, erk = s;
  bdf.solver.method = IntegratorMethod::bdf;
  erk.solver.method = IntegratorMethod::erk;
  ASSERT_EQ(effective_method(s), IntegratorMethod::erk);  // the default for sampled runs
  Scenario tight = bdf;
  tight.solver.rtol = 1e-11;
  tight.solver.atol = 1e-14;
  const RunResult ref = simulate(tight);
  const Channel& q = channel(ref, "q");
  const std::vector<double> qref(q.data.begin(), q.data.end());
  for (double rtol : {1e-4, 1e-6, 1e-8}) {
    const double e_bdf = max_error(bdf, rtol, qref);
    const double e_erk = max_error(erk, rtol, qref);
    EXPECT_LE(e_erk, e_bdf) << "rtol " << rtol;
    EXPECT_LT(e_erk, 1e3 * rtol * 1e-3) << "rtol " << rtol;  // within 1000 atol of the reference
    std::printf("rtol %g: max |q - q_ref| bdf %.3g erk %.3g\n", rtol, e_bdf, e_erk);
  }
}

}  // namespace
}  // namespace wiresim
