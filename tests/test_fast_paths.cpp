// Each fast integrator path against the present one (issue 11): smooth realisations pointwise at
// the study's tolerance, sampled realisations by their metrics within 1 % (a 1e-9 difference
// legitimately flips some sgn(s_k) of a sampled controller).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <utility>
#include <vector>

#include "wiresim/scenario.hpp"
#include "wiresim/simulation.hpp"
#include "wiresim/simulator.hpp"

namespace wiresim {
namespace {

Scenario paper(ControllerKind kind, SwitchRealisation r, IntegratorMethod m) {
  Scenario s = paper_scenario();
  s.controller.kind = kind;
  s.controller.realisation = r;
  s.solver.method = m;
  return s;
}

const Channel& channel(const RunResult& r, const char* name) {
  const Channel* c = r.find(name);
  if (!c) throw std::runtime_error(std::string("no channel ") + name);
  return *c;
}

// The present path's scenario (a) and the other one (b), both of which must finish ok.
void run_both(const Scenario& present, const Scenario& other, bool series, RunResult& a,
              RunResult& b) {
  a = simulate(present, {"present", series});
  b = simulate(other, {"other", series});
  ASSERT_EQ(a.summary.status, RunStatus::ok) << a.summary.message;
  ASSERT_EQ(b.summary.status, RunStatus::ok) << b.summary.message;
}

// `fast` on its own path (b) and on BDF, the present path (a).
void run_fast_and_bdf(const Scenario& fast, bool series, RunResult& a, RunResult& b) {
  Scenario bdf = fast;
  bdf.solver.method = IntegratorMethod::bdf;
  run_both(bdf, fast, series, a, b);
}

// max |a_i| and max |a_i - b_i| over two equally long series.
std::pair<double, double> largest_and_difference(const std::vector<double>& a,
                                                 const std::vector<double>& b) {
  double largest = 0.0, diff = 0.0;
  for (std::size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    largest = std::max(largest, std::abs(a[i]));
    diff = std::max(diff, std::abs(a[i] - b[i]));
  }
  return {largest, diff};
}

// max_k |q_a(t_k) - q_b(t_k)| over the output grid (positions in m, angles in rad).
double max_difference(const RunResult& a, const RunResult& b) {
  const Channel& qa = channel(a, "q");
  const Channel& qb = channel(b, "q");
  EXPECT_EQ(qa.data.size(), qb.data.size());
  double d = 0.0;
  for (std::size_t k = 0; k < std::min(qa.data.size(), qb.data.size()); ++k)
    d = std::max(d, std::abs(qa.data[k] - qb.data[k]));
  return d;
}

struct SmoothCase {
  const char* name;
  ControllerKind kind;
  SwitchRealisation realisation;
  IntegratorMethod method;
};

class SmoothFastPath : public ::testing::TestWithParam<SmoothCase> {};

// Pointwise at the study's tolerance: the paper's rtol 1e-6 / atol 1e-9 allows a global error
// of the order of rtol |q| per method; |q| <= 4 m, so the two solutions must agree within
// 10 rtol max(1, |q|) = 4e-5. A wrong method (a wrong RHS, a missed event) is off by far more.
TEST_P(SmoothFastPath, MatchesBdfPointwiseAtTheStudyTolerance) {
  const SmoothCase c = GetParam();
  Scenario fast = paper(c.kind, c.realisation, c.method);
  fast.solver.horizon = 4.0;  // the manoeuvre (T_f = 3 s) and a second of hold
  fast.output.interval = 0.01;
  RunResult a, b;
  ASSERT_NO_FATAL_FAILURE(run_fast_and_bdf(fast, true, a, b));
  const double d = max_difference(a, b);
  std::printf("%s: max |q_fast - q_bdf| = %.3g (steps bdf %ld, fast %ld)\n", c.name, d,
              a.summary.stats.steps, b.summary.stats.steps);
  const double bound = 10.0 * fast.solver.rtol * 4.0;
  EXPECT_LT(d, bound);
  // The rms tracking errors differ by no more than the trajectories do (triangle inequality;
  // the robust runs track to ~1e-7 m, so a relative comparison would only compare noise).
  EXPECT_NEAR(b.summary.metrics.rms_position, a.summary.metrics.rms_position, bound);
}

INSTANTIATE_TEST_SUITE_P(
    Methods, SmoothFastPath,
    ::testing::Values(SmoothCase{"adaptive_erk", ControllerKind::adaptive,
                                 SwitchRealisation::filippov, IntegratorMethod::erk},
                      SmoothCase{"adaptive_dirk", ControllerKind::adaptive,
                                 SwitchRealisation::filippov, IntegratorMethod::dirk},
                      SmoothCase{"adaptive_adams", ControllerKind::adaptive,
                                 SwitchRealisation::filippov, IntegratorMethod::adams},
                      SmoothCase{"filippov_erk", ControllerKind::robust,
                                 SwitchRealisation::filippov, IntegratorMethod::erk},
                      SmoothCase{"filippov_dirk", ControllerKind::robust,
                                 SwitchRealisation::filippov, IntegratorMethod::dirk},
                      SmoothCase{"layer_dirk", ControllerKind::robust,
                                 SwitchRealisation::boundary_layer, IntegratorMethod::dirk}),
    [](const auto& info) { return std::string(info.param.name); });

class SampledFastPath : public ::testing::TestWithParam<IntegratorMethod> {};

// A sampled run's fast path `b` against BDF's `a` (both ok): every metric within 1 % and the
// same number of controller samples (restarts).
void expect_sampled_metrics_within_one_percent(const RunResult& a, const RunResult& b) {
  const TrackingMetrics& ma = a.summary.metrics;
  const TrackingMetrics& mb = b.summary.metrics;
  auto within = [](double value, double ref, const char* what) {
    EXPECT_NEAR(value, ref, 0.01 * std::abs(ref)) << what;
  };
  within(mb.rms_position, ma.rms_position, "rms_position");
  within(mb.max_position, ma.max_position, "max_position");
  within(mb.rms_attitude, ma.rms_attitude, "rms_attitude");
  within(mb.max_attitude, ma.max_attitude, "max_attitude");
  within(mb.final_position, ma.final_position, "final_position");
  within(b.summary.assumptions.min_tension, a.summary.assumptions.min_tension, "min_tension");
  EXPECT_EQ(b.summary.stats.restarts, a.summary.stats.restarts);
}

// The whole 10 s paper run, sampled at 1 kHz: every metric within 1 % of BDF's, and the same
// number of controller samples (restarts).
TEST_P(SampledFastPath, MetricsWithinOnePercentOfBdf) {
  const Scenario fast = paper(ControllerKind::robust, SwitchRealisation::sampled, GetParam());
  RunResult a, b;
  ASSERT_NO_FATAL_FAILURE(run_fast_and_bdf(fast, false, a, b));
  expect_sampled_metrics_within_one_percent(a, b);
  const TrackingMetrics& ma = a.summary.metrics;
  const TrackingMetrics& mb = b.summary.metrics;
  std::printf("rms position bdf %.9g fast %.9g; steps bdf %ld fast %ld\n", ma.rms_position,
              mb.rms_position, a.summary.stats.steps, b.summary.stats.steps);
  EXPECT_LT(b.summary.stats.steps, a.summary.stats.steps / 5);  // what the fast path is for
}

INSTANTIATE_TEST_SUITE_P(Methods, SampledFastPath,
                         ::testing::Values(IntegratorMethod::erk, IntegratorMethod::dirk),
                         [](const auto& info) {
                           return std::string(info.param == IntegratorMethod::erk ? "erk" : "dirk");
                         });

// The §11 rig sampled at 1 kHz with sat(s_k / phi) in the samples (controller.sample_switching
// = "boundary_layer"; with sgn(s_k) a winch winds its wire in at 0.38 s): the whole 10 s run on
// its default path (automatic: ERK between the samples, bench BM_RigRunRobustSampled1kLayer)
// against BDF, the present path, by its metrics within 1 % and the same samples.
TEST(SampledFastPathRig, WithTheBoundaryLayerInTheSamplesWithinOnePercentOfBdf) {
  Scenario fast = rig_scenario(ControllerKind::robust, SwitchRealisation::sampled);
  fast.controller.sample_switching = SampleSwitching::boundary_layer;
  RunResult a, b;
  ASSERT_NO_FATAL_FAILURE(run_fast_and_bdf(fast, false, a, b));
  EXPECT_EQ(effective_method(fast), IntegratorMethod::erk);
  expect_sampled_metrics_within_one_percent(a, b);
  const TrackingMetrics& ma = a.summary.metrics;
  const TrackingMetrics& mb = b.summary.metrics;
  std::printf("rig sampled (layer): rms position bdf %.9g erk %.9g; min tension bdf %.6g erk "
              "%.6g; steps bdf %ld erk %ld\n",
              ma.rms_position, mb.rms_position, a.summary.assumptions.min_tension,
              b.summary.assumptions.min_tension, a.summary.stats.steps, b.summary.stats.steps);
}

// CVODE's Newton systems solved by Eigen's LU (the elastic plant's default, solver.linear_solver
// = "auto") against SUNDIALS' own dense LU (the present path, "sundials"): the same algorithm,
// different rounding, so the two trajectories agree at the study's tolerance (10 rtol max(1,
// |q|), |q| <= 7 m on the rig), not bit for bit. The whole 10 s §11 rig run, both continuous
// controllers; and the ideal paper run, where "sundials" stays the default (golden files).
struct LinearSolverCase {
  const char* name;
  bool rig;
  ControllerKind kind;
  SwitchRealisation realisation;
};

// Run `other` against `present` (the present path) with full series: the trajectories agree at
// the study's tolerance (10 rtol max(1, |q|), |q| <= 7 m on the rig) and are not bit for bit (a
// bit-identical run would mean the option selected nothing). The work is not asserted: the step
// sequence follows the rounding (docs/performance.md: the paper adaptive run, difference-quotient
// Jacobian, takes 794 steps with sundials, 966 with eigen, 930 with schur).
void expect_pointwise_at_the_tolerance(const char* name, const Scenario& present,
                                       const Scenario& other, const char* label) {
  const RunResult a = simulate(present, {"present", true});
  const RunResult b = simulate(other, {label, true});
  ASSERT_EQ(a.summary.status, RunStatus::ok) << a.summary.message;
  ASSERT_EQ(b.summary.status, RunStatus::ok) << b.summary.message;
  const double d = max_difference(a, b);
  std::printf("%s: max |q_%s - q_present| = %.3g (steps %ld / %ld, setups %ld / %ld)\n", name,
              label, d, a.summary.stats.steps, b.summary.stats.steps, a.summary.stats.lin_setups,
              b.summary.stats.lin_setups);
  const double bound = 10.0 * present.solver.rtol * 7.0;
  EXPECT_LT(d, bound);
  EXPECT_GT(d, 0.0);
  EXPECT_NEAR(b.summary.metrics.rms_position, a.summary.metrics.rms_position, bound);
  EXPECT_NEAR(b.summary.metrics.max_position, a.summary.metrics.max_position, bound);
}

Scenario linear_solver_case(const LinearSolverCase& c) {
  Scenario s = c.rig ? rig_scenario(c.kind, c.realisation)
                     : paper(c.kind, c.realisation, IntegratorMethod::automatic);
  s.output.interval = 0.01;
  return s;
}

// The run of case `c` with `kind` against the same with "sundials" (the present path).
void expect_matches_sundials(const LinearSolverCase& c, LinearSolverKind kind, const char* label) {
  Scenario sun = linear_solver_case(c);
  sun.solver.linear_solver = LinearSolverKind::sundials;
  Scenario other = sun;
  other.solver.linear_solver = kind;
  expect_pointwise_at_the_tolerance(c.name, sun, other, label);
}

const LinearSolverCase kRigAdaptive{"rig_adaptive", true, ControllerKind::adaptive,
                                    SwitchRealisation::boundary_layer};
const LinearSolverCase kRigLayer{"rig_layer", true, ControllerKind::robust,
                                 SwitchRealisation::boundary_layer};
const LinearSolverCase kRigSampled{"rig_sampled", true, ControllerKind::robust,
                                   SwitchRealisation::sampled};
const LinearSolverCase kPaperAdaptive{"paper_adaptive", false, ControllerKind::adaptive,
                                      SwitchRealisation::filippov};
const LinearSolverCase kPaperLayer{"paper_layer", false, ControllerKind::robust,
                                   SwitchRealisation::boundary_layer};

class EigenLinearSolver : public ::testing::TestWithParam<LinearSolverCase> {};

TEST_P(EigenLinearSolver, MatchesSundialsDensePointwiseAtTheStudyTolerance) {
  const LinearSolverCase c = GetParam();
  Scenario automatic = c.rig ? rig_scenario(c.kind, c.realisation)
                             : paper(c.kind, c.realisation, IntegratorMethod::automatic);
  automatic.solver.linear_solver = LinearSolverKind::automatic;
  EXPECT_EQ(effective_linear_solver(automatic),
            c.rig ? LinearSolverKind::eigen : LinearSolverKind::sundials);
  expect_matches_sundials(c, LinearSolverKind::eigen, "eigen");
}

// The Schur-complement solver (solver.linear_solver = "schur", an option, not a default): the
// adapted estimates eliminated first, SUNDIALS' LU on the rest, on the adaptive runs of both
// plants; docs/performance.md ("Seventh session") has its timings.
class SchurLinearSolver : public ::testing::TestWithParam<LinearSolverCase> {};

TEST_P(SchurLinearSolver, MatchesSundialsDensePointwiseAtTheStudyTolerance) {
  expect_matches_sundials(GetParam(), LinearSolverKind::schur, "schur");
}

// A sampled run's estimates are not states (unit_block 0): "schur" is SUNLinSol_Dense, on BDF
// every stored sample the same bits.
TEST(SchurLinearSolverRuns, WithoutEstimatesInTheStateIsTheDenseSolverBitForBit) {
  Scenario sun = paper(ControllerKind::robust, SwitchRealisation::sampled, IntegratorMethod::bdf);
  sun.output.interval = 0.01;
  sun.solver.horizon = 1.0;
  sun.solver.linear_solver = LinearSolverKind::sundials;
  Scenario sch = sun;
  sch.solver.linear_solver = LinearSolverKind::schur;
  const RunResult a = simulate(sun, {"sundials", true});
  const RunResult b = simulate(sch, {"schur", true});
  ASSERT_EQ(a.summary.status, RunStatus::ok) << a.summary.message;
  ASSERT_EQ(b.summary.stats.steps, a.summary.stats.steps);
  const Channel& qa = channel(a, "q");
  const Channel& qb = channel(b, "q");
  ASSERT_EQ(qa.data.size(), qb.data.size());
  EXPECT_EQ(std::memcmp(qa.data.data(), qb.data.data(), qa.data.size() * sizeof(double)), 0);
}

// Forward sensitivities (CVODES reuses the Newton solver for them, simultaneous and staggered
// correctors): dq/dp with "schur" against "sundials" at the sensitivities' own tolerance.
TEST(SchurLinearSolverRuns, SensitivitiesAgreeWithTheDenseSolversInBothCorrectors) {
  for (const bool staggered : {false, true}) {
    Scenario sun = paper(ControllerKind::adaptive, SwitchRealisation::filippov,
                         IntegratorMethod::automatic);
    sun.solver.horizon = 2.0;
    sun.output.interval = 0.01;
    sun.solver.linear_solver = LinearSolverKind::sundials;
    Scenario sch = sun;
    sch.solver.linear_solver = LinearSolverKind::schur;
    SensitivityResult::Settings settings;
    settings.staggered = staggered;
    const std::vector<std::string> keys = {"controller.kd.position", "controller.lambda.attitude"};
    const SensitivityResult a = simulate_sensitivities(sun, keys, {}, settings);
    const SensitivityResult b = simulate_sensitivities(sch, keys, {}, settings);
    ASSERT_EQ(a.run.summary.status, RunStatus::ok) << a.run.summary.message;
    ASSERT_EQ(b.run.summary.status, RunStatus::ok) << b.run.summary.message;
    ASSERT_EQ(a.dq.size(), b.dq.size());
    const auto [largest, diff] = largest_and_difference(a.dq, b.dq);
    std::printf("staggered %d: max |dq_schur - dq_sundials| = %.3g of max |dq| %.3g\n",
                staggered, diff, largest);
    EXPECT_GT(largest, 0.0);
    EXPECT_LT(diff, 1e-4 * largest);
    EXPECT_GT(diff, 0.0);  // the Schur path ran
  }
}

INSTANTIATE_TEST_SUITE_P(
    Runs, SchurLinearSolver,
    ::testing::Values(kRigAdaptive,
                      kPaperAdaptive),
    [](const auto& info) { return std::string(info.param.name); });

INSTANTIATE_TEST_SUITE_P(
    Runs, EigenLinearSolver,
    ::testing::Values(kRigAdaptive,
                      kRigLayer,
                      kPaperAdaptive,
                      kPaperLayer),
    [](const auto& info) { return std::string(info.param.name); });

// solver.wire_solve = "reduced" (the default; geometry.hpp) against "full", the 9 x 9 LU of B
// (the present path). On the rig the commanded tension vectors drive the winches and trolleys,
// so the continuous runs agree at the study's tolerance; the sampled rig run by its metrics
// within 1 %.
class ReducedWireSolve : public ::testing::TestWithParam<LinearSolverCase> {};

TEST_P(ReducedWireSolve, MatchesTheFullLuOfB) {
  const LinearSolverCase c = GetParam();
  Scenario full = linear_solver_case(c);
  full.solver.wire_solve = WireSolveKind::full;
  // the sampled rig with sgn(s_k) winds a wire in at 0.38 s (SampledFastPathRig above)
  full.controller.sample_switching = SampleSwitching::boundary_layer;
  Scenario reduced = full;
  reduced.solver.wire_solve = WireSolveKind::reduced;
  EXPECT_EQ(Scenario{}.solver.wire_solve, WireSolveKind::reduced);
  if (c.realisation == SwitchRealisation::sampled) {
    RunResult a = simulate(full, {"full", false}), b = simulate(reduced, {"reduced", false});
    ASSERT_EQ(a.summary.status, RunStatus::ok) << a.summary.message;
    ASSERT_EQ(b.summary.status, RunStatus::ok) << b.summary.message;
    expect_sampled_metrics_within_one_percent(a, b);
    EXPECT_NE(a.summary.metrics.rms_position, b.summary.metrics.rms_position);  // it selected
    return;
  }
  expect_pointwise_at_the_tolerance(c.name, full, reduced, "reduced");
}

INSTANTIATE_TEST_SUITE_P(
    Runs, ReducedWireSolve,
    ::testing::Values(kRigAdaptive,
                      kRigLayer,
                      kRigSampled),
    [](const auto& info) { return std::string(info.param.name); });

// On the ideal plant under a continuous controller the wire solve feeds only the witnesses and
// the observers (the body moves under the commanded wrench itself; a sampled controller's held
// u_k does drive it): a paper run without restarts takes the same steps to the
// bit with either, and only the wire channels (u, tensions, trolleys, lengths, cond(B)) and the
// located event times move, by rounding.
// The paper's robust run with realisation `r` (10 ms series) with wire_solve "full" (a) and
// "reduced" (b); both must finish ok.
void run_paper_full_and_reduced(SwitchRealisation r, RunResult& a, RunResult& b) {
  Scenario full = paper(ControllerKind::robust, r, IntegratorMethod::automatic);
  full.output.interval = 0.01;
  full.solver.wire_solve = WireSolveKind::full;
  Scenario reduced = full;
  reduced.solver.wire_solve = WireSolveKind::reduced;
  run_both(full, reduced, true, a, b);
}

TEST(ReducedWireSolveRuns, OnTheIdealPlantMovesOnlyTheWireChannelsByRounding) {
  for (const auto r : {SwitchRealisation::filippov, SwitchRealisation::boundary_layer}) {
    RunResult a, b;
    ASSERT_NO_FATAL_FAILURE(run_paper_full_and_reduced(r, a, b));
    ASSERT_EQ(a.summary.stats.restarts, 0);  // its events (trolley limits) restart nothing
    EXPECT_EQ(b.summary.stats.steps, a.summary.stats.steps);
    const Channel& qa = channel(a, "q");
    const Channel& qb = channel(b, "q");
    ASSERT_EQ(qa.data.size(), qb.data.size());
    EXPECT_EQ(std::memcmp(qa.data.data(), qb.data.data(), qa.data.size() * sizeof(double)), 0);
    for (const char* name : {"tension", "cond_B"}) {
      const Channel& ca = channel(a, name);
      const Channel& cb = channel(b, name);
      ASSERT_EQ(ca.data.size(), cb.data.size());
      const auto [largest, diff] = largest_and_difference(ca.data, cb.data);
      std::printf("%s: max |%s_reduced - %s_full| = %.3g of %.3g\n",
                  r == SwitchRealisation::filippov ? "filippov" : "layer", name, name, diff,
                  largest);
      EXPECT_GT(diff, 0.0);
      EXPECT_LT(diff, 1e-12 * largest);
    }
  }
}

// Under the sampled controller the ideal plant applies B's wrench of the held u_k, so there
// the wire solve reaches the motion, by rounding only (docs/model.md, "Plant").
TEST(ReducedWireSolveRuns, UnderTheSampledControllerMovesTheIdealPlantByRounding) {
  RunResult a, b;
  ASSERT_NO_FATAL_FAILURE(run_paper_full_and_reduced(SwitchRealisation::sampled, a, b));
  const double d = max_difference(a, b);
  std::printf("sampled: max |q_reduced - q_full| = %.3g m\n", d);
  EXPECT_GT(d, 0.0);
  EXPECT_LT(d, 1e-12);
}

}  // namespace
}  // namespace wiresim
