// The gain tuner (tuner.hpp, docs/tuning.md): Ceres reduces the objective, independently of
// the thread count; the gradient Ceres uses matches an independent central difference; the
// tuned gains, included by a study, reproduce the reported objective; bad input is an error.
// Built only with the tuner (WIRESIM_HAVE_TUNER). Cheap problem: robust controller with a
// boundary layer, a 1.5 s manoeuvre over a 2 s horizon, two gait scenarios, two gains.
#ifdef WIRESIM_HAVE_TUNER

#include <gtest/gtest.h>
#include <hdf5.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include "wiresim/elastic_plant.hpp"
#include "wiresim/simulation.hpp"
#include "wiresim/simulator.hpp"
#include "wiresim/study.hpp"
#include "wiresim/tuner.hpp"
#include "scratch_dir.hpp"

namespace wiresim {
namespace {

namespace fs = std::filesystem;

// A small boundary-layer study on the paper rails: the training and validation sets differ
// in name, tolerance and body weights.
std::string tiny_study(const std::string& name, const std::string& solver_extra,
                       const std::string& weights) {
  return R"(
[study]
name = ")" +
         name + R"("
[geometry]
file = ")" WIRESIM_SOURCE_DIR R"(/data/paper_rails.toml"
[reference]
start = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]
goal = [1.5, 2.0, 1.0, 0.02, 0.05, 0.1]
duration = 1.5
[loads]
model = "gait"
cadence = 1.8
[controller]
kind = "robust"
sgn = "boundary_layer"
[controller.robust_bounds]
source = "envelope"
[solver]
horizon = 2.0
)" + solver_extra +
         R"([output]
interval = 0.02
[[sweep]]
key = "loads.body_weight"
values = )" +
         weights + "\n";
}

const std::string kTrainStudy =
    tiny_study("tiny_train", "rtol = 1e-10\natol = 1e-13\n", "[600.0, 1000.0]");
const std::string kValidStudy = tiny_study("tiny_valid", "", "[800.0]");

// Low starting gains, so there is something to gain; an effort penalty so that the upper
// bound is not free.
const char* kTune = R"([tune]
name = "tiny"
study = "train.toml"
validation = "valid.toml"
rtol = 1e-10
relative_step = 1e-3
check_step = 1e-2
max_iterations = 6
output = "tuned.toml"

[[tune.variable]]
key = "controller.kd.position"
lower = 50.0
upper = 20000.0
log = true
start = 200.0

[[tune.variable]]
key = "controller.kd.attitude"
lower = 1.0
upper = 500.0
log = true
start = 5.0

[tune.objective]
position_weight = 10.0
attitude_weight = 1.0
sample_interval = 0.02
tension_min = 20.0
tension_weight = 1e-3
effort_weight = 1e-6
)";

/// This process's directory NAME for one test's files, emptied.
fs::path tuner_dir(const std::string& name) {
  return wiresim::testing::scratch_dir("wiresim_tuner", name);
}

/// A scratch directory holding train.toml, valid.toml and the tuning file.
fs::path scratch(const std::string& name, const std::string& tune = kTune,
                 const std::string& train = kTrainStudy) {
  const fs::path dir = tuner_dir(name);
  std::ofstream(dir / "train.toml") << train;
  std::ofstream(dir / "valid.toml") << kValidStudy;
  std::ofstream(dir / "tune.toml") << tune;
  return dir;
}

std::string replace(std::string s, const std::string& from, const std::string& to) {
  const auto at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) s.replace(at, from.size(), to);
  return s;
}

std::string load_error(const std::string& name, const std::string& tune,
                       const std::string& train = kTrainStudy) {
  const fs::path dir = scratch(name, tune, train);
  try {
    load_tune((dir / "tune.toml").string());
  } catch (const StudyError& e) {
    return e.what();
  }
  return "";
}

// One tuning shared by the tests below (the expensive part: ~30 simulations per thread count).
struct Tuned {
  TuneSpec spec;
  TuneReport one, two;
};

const Tuned& tuned() {
  static const Tuned t = [] {
    Tuned r;
    r.spec = load_tune((scratch("shared") / "tune.toml").string());
    TuneOptions opt;
    opt.compare_gradients = false;
    opt.threads = 1;
    r.one = tune(r.spec, opt);
    opt.threads = 2;
    r.two = tune(r.spec, opt);
    return r;
  }();
  return t;
}

TEST(Tuner, CeresLowersTheTrainingObjectiveByAQuarterAndTheThreadCountDoesNotMatter) {
  const Tuned& t = tuned();
  // Margin: at least 25 % lower than at the start (measured: see docs/tuning.md).
  EXPECT_LT(t.one.training_after_cost, 0.75 * t.one.training_before_cost) << t.one.text(t.spec);
  if (std::getenv("WIRESIM_TUNER_PRINT")) std::puts(t.one.text(t.spec).c_str());
  EXPECT_LT(t.one.validation_after_cost, t.one.validation_before_cost);
  // Ceres sums per-thread partial costs in no fixed order: agree to 1e-8 relative.
  ASSERT_EQ(t.one.tuned.size(), t.two.tuned.size());
  for (std::size_t i = 0; i < t.one.tuned.size(); ++i)
    EXPECT_NEAR(t.one.tuned[i], t.two.tuned[i], 1e-8 * std::abs(t.one.tuned[i]));
  EXPECT_NEAR(t.one.training_after_cost, t.two.training_after_cost,
              1e-8 * t.one.training_after_cost);
  EXPECT_FALSE(t.one.ceres_report.empty());
  EXPECT_GT(t.one.evaluations, 0);
}

TEST(Tuner, CeresGradientMatchesAnIndependentCentralDifferenceOfTheObjective) {
  const TuneSpec spec = load_tune((scratch("gradient") / "tune.toml").string());
  std::vector<double> gains;
  for (const TuneVariable& v : spec.variables) gains.push_back(v.start);
  double cost = 0.0;
  const std::vector<double> g = ceres_gradient(spec, gains, spec.relative_step, 2, &cost);
  // Not bit-equal: Ceres sees exp(log(gain)), and sums in its own order.
  EXPECT_NEAR(cost, total_cost(evaluate(spec, spec.training, gains, 2)), 1e-8 * cost);
  // Independent: dF/dx_i = (F(x + h e_i) - F(x - h e_i)) / 2h in x = log(gain), own step.
  double norm = 0.0;
  for (double v : g) norm += v * v;
  norm = std::sqrt(norm);
  for (std::size_t i = 0; i < gains.size(); ++i) {
    const double x = std::log(gains[i]), h = 2e-3;
    std::vector<double> up = gains, down = gains;
    up[i] = std::exp(x + h);
    down[i] = std::exp(x - h);
    const double fd = (total_cost(evaluate(spec, spec.training, up, 2)) -
                       total_cost(evaluate(spec, spec.training, down, 2))) /
                      (2 * h);
    // Tolerance: 1 % of |grad F| (steps differ by 2x/|x|; the objective is smooth here).
    EXPECT_NEAR(g[i], fd, 1e-2 * norm) << spec.variables[i].key;
  }
}

TEST(Tuner, TunedGainsIncludedByAStudyReproduceTheReportedObjective) {
  const Tuned& t = tuned();
  const fs::path dir = scratch("include");
  std::ofstream(dir / "tuned.toml") << gains_fragment(t.spec, t.one.tuned);
  // The training study with the fragment included: the same runs, the tuned gains.
  std::ofstream(dir / "check.toml") << "include = [\"tuned.toml\"]\n" << kTrainStudy;
  const Study check = load_study((dir / "check.toml").string());
  ASSERT_EQ(check.runs.size(), t.spec.training.runs.size());
  double cost = 0.0;
  for (const RunSpec& r : check.runs) {
    EXPECT_DOUBLE_EQ(r.scenario.controller.kd[0], t.one.tuned[0]);
    EXPECT_DOUBLE_EQ(r.scenario.controller.kd[3], t.one.tuned[1]);
    RunOptions opt;
    opt.id = r.id;
    const RunResult res = simulate(r.scenario, opt);
    cost += score_run(r.scenario, res, t.spec.objective, nullptr).cost;
  }
  // Same scenarios, same values (the fragment round-trips doubles exactly): same cost.
  EXPECT_NEAR(cost, t.one.training_after_cost, 1e-12 * cost);
}

// tune.bounds_line_search = false reaches Ceres: no projected line search along the steps
// (Ceres' default, true, makes one on every step of this bounded problem).
TEST(Tuner, BoundsLineSearchOffMakesNoLineSearchSteps) {
  const TuneSpec spec = load_tune(
      (scratch("nolinesearch", replace(kTune, "max_iterations = 6",
                                       "max_iterations = 3\nbounds_line_search = false")) /
       "tune.toml")
          .string());
  ASSERT_FALSE(spec.bounds_line_search);
  TuneOptions opt;
  opt.compare_gradients = false;
  opt.kkt_check = false;
  const TuneReport off = tune(spec, opt);
  EXPECT_EQ(off.line_search_steps, 0);
  EXPECT_EQ(off.line_search_gradient_time, 0.0);
  EXPECT_EQ(off.jacobian_evaluations, off.successful_steps) << "one Jacobian per accepted point";
  EXPECT_LT(off.training_after_cost, off.training_before_cost);
  // Ceres' default evaluates the Jacobian at every step's trial point as well
  EXPECT_GT(tuned().one.jacobian_evaluations, tuned().one.successful_steps);
  EXPECT_GT(tuned().one.line_search_gradient_time, 0.0);
  EXPECT_NE(off.text(spec).find("(tune.bounds_line_search = false: 0 projected line-search steps"),
            std::string::npos);
  EXPECT_NE(load_error("badlinesearch", replace(kTune, "max_iterations = 6",
                                                "max_iterations = 6\nbounds_line_search = 1"))
                .find("key 'tune.bounds_line_search': expected true or false"),
            std::string::npos);
}

TEST(Tuner, VariableNamingNoGainIsAnErrorWithTheNearestGain) {
  const std::string e = load_error(
      "badkey", replace(kTune, "\"controller.kd.position\"", "\"controller.kd.postion\""));
  EXPECT_NE(e.find("tune.toml:12:7: key 'tune.variable[0].key'"), std::string::npos) << e;
  EXPECT_NE(e.find("did you mean 'controller.kd.position'"), std::string::npos) << e;
}

TEST(Tuner, UnknownKeyInTheTuningFileIsAnErrorWithTheNearestKey) {
  const std::string e = load_error("unknown", replace(kTune, "rtol = 1e-10", "rtool = 1e-10"));
  EXPECT_NE(e.find("key 'tune.rtool'"), std::string::npos) << e;
  EXPECT_NE(e.find("did you mean 'tune.rtol'"), std::string::npos) << e;
}

// Every table's keys are the declared ones (fields.hpp, tune_table_keys): a misspelt key in
// [tune.objective] or [[tune.variable]] names file, key and line and the nearest declared key.
TEST(Tuner, MisspeltObjectiveOrVariableKeyNamesTheNearestDeclaredKey) {
  std::string e =
      load_error("objkey", replace(kTune, "sample_interval = 0.02", "sample_intervall = 0.02"));
  EXPECT_NE(e.find("tune.toml:28:20: key 'tune.objective.sample_intervall'"), std::string::npos)
      << e;
  EXPECT_NE(e.find("did you mean 'tune.objective.sample_interval'"), std::string::npos) << e;
  e = load_error("varkey", replace(kTune, "start = 5.0", "strat = 5.0"));
  EXPECT_NE(e.find("key 'tune.variable[1].strat'"), std::string::npos) << e;
  EXPECT_NE(e.find("did you mean 'tune.variable[1].start'"), std::string::npos) << e;
}

TEST(Tuner, InvertedOrInfiniteBoundsAreErrors) {
  std::string e = load_error("inverted", replace(kTune, "upper = 20000.0", "upper = 10.0"));
  EXPECT_NE(e.find("key 'tune.variable[0].upper'"), std::string::npos) << e;
  EXPECT_NE(e.find("inverted"), std::string::npos) << e;
  e = load_error("infinite", replace(kTune, "upper = 20000.0", "upper = inf"));
  EXPECT_NE(e.find("key 'tune.variable[0].upper'"), std::string::npos) << e;
  EXPECT_NE(e.find("must be finite"), std::string::npos) << e;
  e = load_error("logzero", replace(kTune, "lower = 50.0", "lower = 0.0"));
  EXPECT_NE(e.find("log variable needs lower > 0"), std::string::npos) << e;
}

TEST(Tuner, EmptyOrMissingTrainingSetIsAnError) {
  std::string e = load_error("nostudy", replace(kTune, "study = \"train.toml\"\n", ""));
  EXPECT_NE(e.find("key 'tune.study': missing required key"), std::string::npos) << e;
  // A training study whose sweep has no values: the study loader's error, naming its file.
  e = load_error("emptysweep", kTune, replace(kTrainStudy, "[600.0, 1000.0]", "[]"));
  EXPECT_NE(e.find("train.toml"), std::string::npos) << e;
  EXPECT_NE(e.find("sweep[0].values"), std::string::npos) << e;
  EXPECT_NE(e.find("empty"), std::string::npos) << e;
}

TEST(Tuner, ScenarioFailingAtTheStartingGainsIsAnError) {
  // A step budget of 50 steps: the run fails (solver_failure) before the horizon.
  const fs::path dir = scratch(
      "failstart", kTune, replace(kTrainStudy, "horizon = 2.0", "horizon = 2.0\nmax_steps = 50"));
  const TuneSpec spec = load_tune((dir / "tune.toml").string());
  TuneOptions opt;
  opt.compare_gradients = false;
  try {
    tune(spec, opt);
    FAIL() << "expected an error";
  } catch (const StudyError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("key 'tune.study'"), std::string::npos) << m;
    EXPECT_NE(m.find("fails at the starting gains"), std::string::npos) << m;
  }
}

TEST(Tuner, RunFailingDuringTheSearchGetsALargeFinitePenalty) {
  const TuneSpec spec = load_tune((scratch("penalty") / "tune.toml").string());
  const Scenario& s = spec.training.runs[0].scenario;
  RunResult failed;
  failed.summary.id = "run-00000";
  failed.summary.status = RunStatus::solver_failure;
  failed.summary.message = "CVode: CV_TOO_MUCH_WORK";
  std::vector<double> r(residual_count(s, spec.objective));
  const ScenarioScore sc = score_run(s, failed, spec.objective, r.data());
  for (double v : r) ASSERT_TRUE(std::isfinite(v));
  EXPECT_DOUBLE_EQ(sc.cost, 0.5 * spec.objective.failure_penalty * spec.objective.failure_penalty);
  EXPECT_EQ(sc.status, RunStatus::solver_failure);
}

TEST(Tuner, StudyThatSweepsATunedGainIsAnErrorNamingTheSweptKey) {
  const std::string e =
      load_error("sweptgain", kTune,
                 replace(kTrainStudy, "[[sweep]]",
                         "[[sweep]]\nkey = \"controller.kd\"\nvalues = [100.0, 200.0]\n[[sweep]]"));
  EXPECT_NE(e.find("key 'tune.study'"), std::string::npos) << e;
  EXPECT_NE(e.find("'controller.kd' is swept by the study and set by the tuner"), std::string::npos)
      << e;
}

// --- Exact gradients (issue 12): tune.gradient = "sensitivities" ----------------------------

// The central difference of training run 0's m residuals in log x_j = log gains_j, step h.
std::vector<double> residual_difference(const TuneSpec& spec, const std::vector<double>& gains,
                                        int j, double h, int m) {
  std::vector<double> up = gains, down = gains, ru(m), rd(m), d(m);
  up[j] = gains[j] * std::exp(h);
  down[j] = gains[j] * std::exp(-h);
  residuals_and_jacobian(spec, 0, up, ru.data(), nullptr);
  residuals_and_jacobian(spec, 0, down, rd.data(), nullptr);
  for (int i = 0; i < m; ++i) d[i] = (ru[i] - rd[i]) / (2 * h);
  return d;
}

// The analytic Jacobian of one training run's residuals (CVODES forward sensitivities through
// score_run's chain rule) against central differences of the same residuals in x = log gain,
// within the central difference's own error (|CD(h) - CD(h/2)|, step halving) plus the
// integration noise it divides (rtol times the residual's scale, over the step).
TEST(TunerSensitivities, AnalyticJacobianMatchesCentralDifferencesOfTheSameResiduals) {
  // Shorter horizon than the tuning tests (the CDs of 2N runs are the expensive part); the
  // tension floor is raised to 250 N so that the slack hinge is active on part of the run
  // (the tensions range over 210 .. 640 N).
  const std::string tune = replace(
      replace(kTune, "max_iterations = 6", "max_iterations = 6\ngradient = \"sensitivities\""),
      "tension_min = 20.0", "tension_min = 250.0");
  // Started off the reference, so that the errors (and their derivatives) are well above
  // the integration noise.
  const std::string train =
      replace(replace(replace(kTrainStudy, "horizon = 2.0", "horizon = 0.6"), "duration = 1.5",
                      "duration = 0.5"),
              "[controller]",
              "[initial]\npose_offset = [0.02, -0.01, 0.015, 0.01, -0.02, 0.03]\n[controller]");
  const TuneSpec spec = load_tune((scratch("jacobian", tune, train) / "tune.toml").string());
  ASSERT_EQ(spec.gradient, TuneGradient::sensitivities);
  const Scenario& s = spec.training.runs[0].scenario;
  const int m = residual_count(s, spec.objective);
  const int nv = static_cast<int>(spec.variables.size());
  // The gains as Ceres decodes them from x = log(gain), so that its evaluation below is
  // the same run.
  std::vector<double> gains;
  for (const TuneVariable& v : spec.variables) gains.push_back(std::exp(std::log(v.start)));
  std::vector<double> r(m), jac(static_cast<std::size_t>(m) * nv), r0(m);
  const ScenarioScore sc = residuals_and_jacobian(spec, 0, gains, r.data(), jac.data());
  ASSERT_EQ(sc.status, RunStatus::ok) << sc.message;
  // The residuals of the sensitivity run are the plain run's (to the integration tolerance).
  residuals_and_jacobian(spec, 0, gains, r0.data(), nullptr);
  double rmax = 0.0;
  for (int i = 0; i < m; ++i) rmax = std::max(rmax, std::abs(r0[i]));
  for (int i = 0; i < m; ++i) ASSERT_NEAR(r[i], r0[i], 1e-7 * rmax) << "residual " << i;
  std::printf("tension %.1f .. %.1f N\n", sc.min_tension, sc.max_tension);
  int active_hinges = 0;
  for (int i = 0; i < m; ++i)
    if (i % 6 >= 2 && i % 6 <= 4 && r[i] > 0) ++active_hinges;
  EXPECT_GT(active_hinges, 0) << "the slack hinge should be active somewhere";

  // Residual scale per kind (|q| ~ 2.5 m, |t| from the run), times rtol: the noise floor.
  const double scale = 1.0 / std::sqrt(m / 6.0);
  double tmax = std::max(std::abs(sc.max_tension), std::abs(sc.min_tension));
  const double noise[6] = {1e-10 * spec.objective.position_weight * scale * 3.0,
                           1e-10 * spec.objective.attitude_weight * scale * 1.0,
                           1e-10 * spec.objective.tension_weight * scale * tmax,
                           1e-10 * spec.objective.tension_weight * scale * tmax,
                           1e-10 * spec.objective.tension_weight * scale * tmax,
                           1e-10 * spec.objective.effort_weight * scale * tmax * 2.0};
  const auto cd = [&](int j, double h) { return residual_difference(spec, gains, j, h, m); };
  for (int j = 0; j < nv; ++j) {
    const double h = 2e-3;
    const std::vector<double> d1 = cd(j, h), d2 = cd(j, h / 2);
    double worst = 0.0, jmax = 0.0, signal = 0.0;
    int at = 0;
    for (int i = 0; i < m; ++i) {
      const double a = jac[static_cast<std::size_t>(i) * nv + j];
      const double est = std::abs(d1[i] - d2[i]) + noise[i % 6] / (h / 2);
      if (std::abs(a - d2[i]) / est > worst) at = i;
      worst = std::max(worst, std::abs(a - d2[i]) / est);
      jmax = std::max(jmax, std::abs(a));
      signal = std::max(signal, std::abs(a) / (noise[i % 6] / (h / 2)));
    }
    std::printf("  worst at residual %d (sample %d, kind %d): J %.9e CD(h) %.9e CD(h/2) %.9e\n", at,
                at / 6, at % 6, jac[static_cast<std::size_t>(at) * nv + j], d1[at], d2[at]);
    std::printf(
        "%-28s max|dr/dx| %.3e (%.0f x the noise floor)  worst |J - CD| / (CD error) "
        "%.3f\n",
        spec.variables[j].key.c_str(), jmax, signal, worst);
    // The column is not trivially zero: far above the CD's noise floor somewhere.
    EXPECT_GT(signal, 100.0) << spec.variables[j].key;
    EXPECT_LE(worst, 1.0) << spec.variables[j].key;
  }

  // Ceres' gradient through the analytic cost function is J^T r over the training runs.
  double cost = 0.0;
  const std::vector<double> g =
      ceres_gradient(spec, gains, spec.relative_step, 1, &cost, TuneGradient::sensitivities);
  std::vector<double> jtr(nv, 0.0);
  double c2 = 0.0;
  for (std::size_t run = 0; run < spec.training.runs.size(); ++run) {
    std::vector<double> rr(m), jj(static_cast<std::size_t>(m) * nv);
    residuals_and_jacobian(spec, static_cast<int>(run), gains, rr.data(), jj.data());
    for (int i = 0; i < m; ++i) {
      c2 += 0.5 * rr[i] * rr[i];
      for (int k = 0; k < nv; ++k) jtr[k] += jj[static_cast<std::size_t>(i) * nv + k] * rr[i];
    }
  }
  EXPECT_NEAR(cost, c2, 1e-12 * c2);
  for (int k = 0; k < nv; ++k) EXPECT_NEAR(g[k], jtr[k], 1e-10 * std::abs(jtr[k])) << k;
}

TEST(TunerSensitivities, BadGradientValueIsAnErrorNamingTheKeyAndLine) {
  const std::string e = load_error(
      "badgradient",
      replace(kTune, "max_iterations = 6", "max_iterations = 6\ngradient = \"sensitivity\""));
  EXPECT_NE(e.find("tune.toml:9:12: key 'tune.gradient'"), std::string::npos) << e;
  EXPECT_NE(e.find("did you mean \"sensitivities\""), std::string::npos) << e;
}

TEST(TunerSensitivities, SampledTrainingRunRefusesSensitivitiesWithTheReason) {
  const std::string e = load_error(
      "sampledsens",
      replace(kTune, "max_iterations = 6", "max_iterations = 6\ngradient = \"sensitivities\""),
      replace(kTrainStudy, "sgn = \"boundary_layer\"", "sgn = \"sampled\"\nsample_rate = 1000.0"));
  EXPECT_NE(e.find("key 'tune.gradient'"), std::string::npos) << e;
  EXPECT_NE(e.find("sampled-data controller"), std::string::npos) << e;
  EXPECT_NE(e.find("gradient = \"central\""), std::string::npos) << e;
}

// Planted gains (issue 12): a reference trajectory generated with known Λ_position and
// K_D,position on the boundary-layer realisation (ideal plant, 0.4 s, started off the
// reference so that both gains shape the transient); from 40 % / 50 % away, least squares on
// the pose difference with the exact Jacobian recovers them to 1e-6 relative in a few
// Levenberg-Marquardt iterations, and Ceres stops by its gradient or function tolerance.
const char* kPlantedStudy = R"([study]
name = "planted"
[geometry]
file = ")" WIRESIM_SOURCE_DIR R"(/data/paper_rails.toml"
[reference]
start = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]
goal = [1.5, 2.0, 1.0, 0.02, 0.05, 0.1]
duration = 0.4
[initial]
pose_offset = [0.02, -0.01, 0.015, 0.01, -0.02, 0.03]
[controller]
kind = "robust"
sgn = "boundary_layer"
[solver]
horizon = 0.4
rtol = 1e-10
atol = 1e-13
[output]
interval = 0.02
)";

const char* kPlantedTune = R"([tune]
name = "planted"
study = "train.toml"
validation = "valid.toml"
gradient = "sensitivities"
rtol = 1e-10
max_iterations = 30
# Stop at the noise floor: at rtol 1e-10 the residuals carry integration noise (~1e-8 here,
# cost ~5e-17), so |J^T r| cannot fall much below |J| 1e-8 ~ 3e-9 (measured); Ceres' default
# 1e-10 is then never reached and the run ends by the parameter tolerance one step later.
gradient_tolerance = 1e-7

[[tune.variable]]
key = "controller.lambda.position"
lower = 1.0
upper = 100.0
log = true
start = 14.0
reference = 10.0

[[tune.variable]]
key = "controller.kd.position"
lower = 100.0
upper = 20000.0
log = true
start = 1000.0
reference = 2000.0

[tune.objective]
kind = "trajectory"
position_weight = 1000.0
attitude_weight = 1000.0
sample_interval = 0.02
)";

TEST(TunerSensitivities, PlantedGainsAreRecoveredFromTheTrajectoryDifference) {
  const fs::path dir = tuner_dir("planted");
  std::ofstream(dir / "train.toml") << kPlantedStudy;
  std::ofstream(dir / "valid.toml") << kPlantedStudy;
  std::ofstream(dir / "tune.toml") << kPlantedTune;
  const TuneSpec spec = load_tune((dir / "tune.toml").string());
  ASSERT_EQ(spec.objective.kind, ObjectiveKind::trajectory);
  ASSERT_EQ(spec.training_reference.size(), 1u);
  TuneOptions opt;
  opt.compare_gradients = false;
  const TuneReport rep = tune(spec, opt);
  if (std::getenv("WIRESIM_TUNER_PRINT")) std::puts(rep.text(spec).c_str());
  EXPECT_GT(rep.training_before_cost, 1e-4) << "the start must be away from the reference";
  for (std::size_t i = 0; i < spec.variables.size(); ++i) {
    const double ref = spec.variables[i].reference;
    std::printf("%-28s start %.6g tuned %.12g reference %.6g (rel. err %.2e)\n",
                spec.variables[i].key.c_str(), rep.start[i], rep.tuned[i], ref,
                std::abs(rep.tuned[i] / ref - 1.0));
    EXPECT_NEAR(rep.tuned[i], ref, 1e-6 * ref) << spec.variables[i].key;
  }
  const std::size_t iterations = rep.iteration_costs.size() - 1;
  std::printf("Ceres: %zu iterations, %s; cost %.3e -> %.3e\n", iterations, rep.termination.c_str(),
              rep.iteration_costs.front(), rep.iteration_costs.back());
  EXPECT_LE(iterations, 10u) << rep.ceres_report;
  EXPECT_TRUE(rep.converged) << rep.ceres_report;
  EXPECT_TRUE(rep.termination.find("Gradient tolerance") != std::string::npos ||
              rep.termination.find("Function tolerance") != std::string::npos)
      << rep.termination;
}

// The golden tuning file (tests/data/tune/tune_golden.h5, written by scripts/make-tune-golden.sh
// with main's tuner before the tuner set gains through the field table): two Ceres iterations.
std::vector<double> golden_doubles(hid_t file, const char* dataset) {
  const hid_t ds = H5Dopen2(file, dataset, H5P_DEFAULT);
  EXPECT_GE(ds, 0) << dataset;
  if (ds < 0) return {};
  const hid_t space = H5Dget_space(ds);
  const hssize_t n = H5Sget_simple_extent_npoints(space);
  std::vector<double> v(static_cast<std::size_t>(n));
  EXPECT_GE(H5Dread(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
  H5Sclose(space);
  H5Dclose(ds);
  return v;
}

double golden_attribute(hid_t file, const char* name) {
  double v = 0.0;
  const hid_t a = H5Aopen(file, name, H5P_DEFAULT);
  EXPECT_GE(a, 0) << name;
  if (a < 0) return v;
  EXPECT_GE(H5Aread(a, H5T_NATIVE_DOUBLE, &v), 0);
  H5Aclose(a);
  return v;
}

TEST(Tuner, GoldenTwoIterationsReproducePerIterationCostsAndFinalGainsTo1e10) {
  const std::string dir = WIRESIM_SOURCE_DIR "/tests/data/tune/";
  const TuneSpec spec = load_tune(dir + "tune.toml");
  ASSERT_EQ(spec.max_iterations, 2);
  TuneOptions opt;
  opt.threads = 1;  // Ceres sums per-thread partial costs in no fixed order
  opt.compare_gradients = false;
  const TuneReport rep = tune(spec, opt);

  const hid_t file = H5Fopen((dir + "tune_golden.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  const std::vector<double> costs = golden_doubles(file, "iterations/cost");
  const std::vector<double> gains = golden_doubles(file, "variables/tuned");
  const std::vector<double> start = golden_doubles(file, "variables/start");
  const double before = golden_attribute(file, "training_cost_before");
  const double after = golden_attribute(file, "training_cost_after");
  const double valid_after = golden_attribute(file, "validation_cost_after");
  H5Fclose(file);

  // Iteration 0 is the start; two iterations follow (either may be an unsuccessful step).
  ASSERT_EQ(costs.size(), 3u);
  ASSERT_EQ(rep.iteration_costs.size(), costs.size());
  for (std::size_t i = 0; i < costs.size(); ++i)
    EXPECT_NEAR(rep.iteration_costs[i], costs[i], 1e-10 * costs[i]) << "iteration " << i;
  ASSERT_EQ(rep.tuned.size(), gains.size());
  for (std::size_t i = 0; i < gains.size(); ++i) {
    EXPECT_NEAR(rep.start[i], start[i], 1e-10 * start[i]) << spec.variables[i].key;
    EXPECT_NEAR(rep.tuned[i], gains[i], 1e-10 * gains[i]) << spec.variables[i].key;
  }
  // The tuning moved: the golden gains are not the start (the test could not pass vacuously).
  EXPECT_GT(std::abs(gains[0] / start[0] - 1.0), 1e-3);
  EXPECT_NEAR(rep.training_before_cost, before, 1e-10 * before);
  EXPECT_NEAR(rep.training_after_cost, after, 1e-10 * after);
  EXPECT_NEAR(rep.validation_after_cost, valid_after, 1e-10 * valid_after);
}

// --- the rig example (issue 12; docs/tuning.md, "The rig example") ---------------------------

// The rig studies' common opening (name, §11's rails and body, the reference's start) and their
// gait loads of a body-weight-support rig.
std::string rig_study_head(const std::string& name) {
  return R"(
[study]
name = ")" +
         name + R"("
[geometry]
file = ")" WIRESIM_SOURCE_DIR R"(/data/rig_rails.toml"
[body]
mass = 10.0
inertia = [0.225, 0.225, 0.45]
[reference]
start = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]
)";
}
const char* kRigInitialEstimate = R"([controller.initial_estimate]
mass = 8.0
force = [25.0, 0.0, 450.0]
torque = [0.0, 0.0, 0.0]
inertia_fraction = 0.5
)";
const char* kRigGaitLoads = R"([loads]
model = "gait"
cadence = 1.0
support_fraction = 0.45
support_amplitude = 0.15
foot_lever = [0.0, 0.02, 0.05]
)";

// The rig studies' end: the horizon, a 20 ms output grid and the sweep over (W, level, the
// initial force estimate).
std::string rig_study_tail(const std::string& horizon, const std::string& sweep_values) {
  return "[solver]\nhorizon = " + horizon + R"(
[output]
interval = 0.02
[[sweep]]
keys = ["loads.body_weight", "loads.level", "controller.initial_estimate.force_z"]
values = )" + sweep_values + "\n";
}

// The rig of MODEL.md §11 on the elastic plant, robust law with the boundary layer, gait loads
// of a body-weight-support rig, a short manoeuvre (1 s, 1.5 s horizon) so that the test takes
// seconds: the shape of studies/tune_rig.toml, not its numbers.
std::string rig_study(const std::string& name, const std::string& sgn,
                      const std::string& sweep_values) {
  return rig_study_head(name) + R"(goal = [1.0, 1.5, 1.0, 0.01, 0.03, 0.07]
duration = 1.0
)" + kRigGaitLoads +
         R"([plant]
kind = "elastic"
[controller]
kind = "robust"
sgn = ")" +
         sgn + R"("
sample_switching = "boundary_layer"
eta = { position = 5.0 }
boundary_layer = { position = 0.2, attitude = 2.0 }
[controller.adaptation_rate]
mass = 10.0
force = 1e3
torque = 20.0
inertia = 0.1
)" + kRigInitialEstimate +
         R"([controller.robust_bounds]
source = "envelope"
)" + rig_study_tail("1.5", sweep_values);
}

// The rig tuning problems' shared parts: Lambda and K_D position, and the objective's weights.
const std::string kRigLambdaKd = R"([[tune.variable]]
key = "controller.lambda"
lower = 1.0
upper = 30.0
log = true
start = 5.0

[[tune.variable]]
key = "controller.kd.position"
lower = 50.0
upper = 3000.0
log = true
start = 300.0
)";
const std::string kRigObjective = R"([tune.objective]
position_weight = 10.0
attitude_weight = 1.0
tension_min = 50.0
tension_max = 400.0
tension_weight = 1e-2
)";

const std::string kRigTune = R"([tune]
name = "rig"
study = "train.toml"
validation = "valid.toml"
sampled_validation = "sampled.toml"
rtol = 1e-8
max_iterations = 2
output = "tuned.toml"

)" + kRigLambdaKd + R"(
[[tune.variable]]
key = "controller.kd.attitude"
lower = 1.0
upper = 8.0
log = true
start = 8.0

)" + kRigObjective;

// Two iterations on a two-run rig problem: the objective falls; the report's KKT check is
// consistent with its own numbers (the variable started on its upper bound and tracking wants
// more of it, so it stays there with g <= 0); the gradient at the start is the configured
// one; the tension penalty reads the elastic plant's ACTUAL rope tension (never negative, the
// stored `tension` series, not the command); stability at t = 0 is reported for every elastic
// run at both gain sets; the sampled boundary-layer validation runs are scored.
TEST(TunerRig, TwoIterationsLowerTheObjectiveAndTheKktReportIsConsistent) {
  const fs::path dir = tuner_dir("rig");
  std::ofstream(dir / "train.toml")
      << rig_study("rig_train", "boundary_layer", "[[600.0, 0.1, 270.0], [1100.0, 0.2, 495.0]]");
  std::ofstream(dir / "valid.toml")
      << rig_study("rig_valid", "boundary_layer", "[[900.0, 0.15, 405.0]]");
  std::ofstream(dir / "sampled.toml")
      << rig_study("rig_sampled", "sampled", "[[900.0, 0.15, 405.0]]");
  std::ofstream(dir / "tune.toml") << kRigTune;
  const TuneSpec spec = load_tune((dir / "tune.toml").string());
  ASSERT_EQ(spec.training.runs.size(), 2u);
  ASSERT_EQ(spec.sampled_validation.runs.size(), 1u);
  EXPECT_EQ(spec.sampled_validation.runs[0].scenario.controller.sample_switching,
            SampleSwitching::boundary_layer);
  TuneOptions opt;
  opt.threads = 2;
  const TuneReport rep = tune(spec, opt);
  const std::string text = rep.text(spec);
  if (std::getenv("WIRESIM_TUNER_PRINT")) std::puts(text.c_str());
  EXPECT_LT(rep.training_after_cost, rep.training_before_cost) << text;
  // tracking + penalty = the objective, per set
  for (const auto* set : {&rep.training_before, &rep.training_after, &rep.validation_after}) {
    const ObjectiveParts p = objective_parts(*set);
    EXPECT_NEAR(p.tracking + p.penalty, total_cost(*set), 1e-12 * total_cost(*set));
    EXPECT_GT(p.tracking, 0.0);
  }
  // the KKT check
  const std::size_t n = spec.variables.size();
  ASSERT_EQ(rep.kkt_start.gradient.size(), n);
  ASSERT_EQ(rep.kkt_end.gradient.size(), n);
  ASSERT_EQ(rep.kkt_end.sign_ok.size(), n);
  for (std::size_t i = 0; i < n; ++i) {
    EXPECT_EQ(rep.kkt_start.gradient[i], rep.gradient.gradient_a[i]) << "the start's gradient";
    const double g = rep.kkt_end.gradient[i];
    const int b = rep.on_bound[i];
    EXPECT_EQ(rep.kkt_end.sign_ok[i], b < 0 ? g >= 0 : b > 0 ? g <= 0 : 1) << i;
  }
  EXPECT_EQ(rep.on_bound[2], 1) << "K_D attitude starts on its upper bound";
  EXPECT_LT(rep.kkt_start.gradient[2], 0.0) << "tracking wants more K_D attitude";
  EXPECT_EQ(rep.kkt_end.sign_ok[2], 1);
  EXPECT_LE(rep.kkt_end.projected_norm, rep.kkt_end.norm * (1 + 1e-12));
  // |P(x - g) - x| drops the outward component at the active bound
  EXPECT_LT(rep.kkt_start.projected_norm, rep.kkt_start.norm);
  EXPECT_NE(text.find("upper, g <= 0: KKT holds"), std::string::npos) << text;
  EXPECT_FALSE(rep.termination_type.empty());
  EXPECT_GT(rep.ceres_gradient_start, 0.0);
  // actual tensions: the elastic rope never pushes, and the score is the stored series'
  for (const ScenarioScore& sc : rep.training_after) {
    ASSERT_EQ(sc.status, RunStatus::ok) << sc.message;
    EXPECT_GE(sc.min_tension, 0.0);
  }
  {
    RunOptions ro;
    ro.record_series = true;
    const std::vector<RunSpec> runs =
        resolve_runs(spec.training, spec.variables, rep.tuned, spec.rtol);
    const RunResult res = simulate(runs[0].scenario, ro);
    const Channel* ten = res.find("tension");
    const Channel* cmd = res.find("tension_cmd");
    ASSERT_TRUE(ten && cmd);
    double lo = 1e300, diff = 0.0;
    for (std::size_t k = 0; k < ten->samples(); ++k)
      for (int i = 0; i < 3; ++i) {
        lo = std::min(lo, ten->data[3 * k + i]);
        diff = std::max(diff, std::abs(ten->data[3 * k + i] - cmd->data[3 * k + i]));
      }
    EXPECT_DOUBLE_EQ(score_run(runs[0].scenario, res, spec.objective, nullptr).min_tension, lo);
    EXPECT_GT(diff, 1e-3) << "the actual tension is not the command on the elastic plant";
  }
  // stability at t = 0 of every elastic run (2 + 1 + 1), start and tuned
  EXPECT_EQ(rep.stability_start.runs, 4);
  EXPECT_EQ(rep.stability_tuned.runs, 4);
  EXPECT_TRUE(rep.stability_start.stable) << "MODEL.md §11: stable at t = 0";
  EXPECT_LT(rep.stability_start.max_real_servos, 0.0);
  // the sampled boundary-layer validation run
  ASSERT_EQ(rep.sampled_before.size(), 1u);
  ASSERT_EQ(rep.sampled_after.size(), 1u);
  EXPECT_EQ(rep.sampled_before[0].status, RunStatus::ok) << rep.sampled_before[0].message;
  EXPECT_GT(rep.sampled_before_cost, 0.0);
  // the tuned-gains fragment, included by the validation study, reproduces the reported
  // validation objective (the fragment round-trips the doubles; same scenarios, same rtol)
  std::ofstream(dir / "tuned.toml") << gains_fragment(spec, rep.tuned);
  std::ofstream(dir / "check.toml")
      << "include = [\"tuned.toml\"]\n"
      << replace(rig_study("rig_valid", "boundary_layer", "[[900.0, 0.15, 405.0]]"), "[solver]\n",
                 "[solver]\nrtol = 1e-8\natol = 1.0000000000000001e-11\n");  // = 1e-8 * 1e-3 as the
                                                                             // tuner computes it
  {
    const Study check = load_study((dir / "check.toml").string());
    ASSERT_EQ(check.runs.size(), 1u);
    RunOptions cro;
    cro.record_series = true;
    const RunResult cres = simulate(check.runs[0].scenario, cro);
    const double c = score_run(check.runs[0].scenario, cres, spec.objective, nullptr).cost;
    EXPECT_NEAR(c, rep.validation_after_cost, 1e-12 * c);
  }
  // the HDF5 report holds the new items
  write_tune_file((dir / "rig.h5").string(), spec, rep);
  const hid_t f = H5Fopen((dir / "rig.h5").string().c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  for (const char* obj : {"kkt", "stability_start", "stability_tuned", "sampled_validation"})
    EXPECT_GT(H5Lexists(f, obj, H5P_DEFAULT), 0) << obj;
  for (const char* attr :
       {"termination_type", "training_tracking_before", "validation_penalty_after"})
    EXPECT_GT(H5Aexists(f, attr), 0) << attr;
  H5Fclose(f);
}

// The stability penalty (tune.objective.stability_weight): one more residual per run, equal to
// w_s max(0, max Re(eig at t = 0) + margin) with the eigenvalues `wiresim check` computes; off
// by default (no residual); refused with sensitivities.
TEST(TunerRig, StabilityPenaltyIsTheEigenvalueHingeAtTheStart) {
  Scenario s = rig_scenario(ControllerKind::robust, SwitchRealisation::boundary_layer);
  s.solver.horizon = 0.2;
  s.output.interval = 0.02;
  RunOptions ro;
  ro.record_series = true;
  const RunResult res = simulate(s, ro);
  ASSERT_EQ(res.summary.status, RunStatus::ok) << res.summary.message;
  TuneObjective ob;
  const int m0 = residual_count(s, ob);
  ob.stability_weight = 0.5;
  const double e = elastic_stability_at_start(s).max_real_servos;
  ASSERT_LT(e, 0.0);  // MODEL.md §11: stable at t = 0
  for (const double margin : {0.0, -e + 3.0}) {
    ob.stability_margin = margin;
    ASSERT_EQ(residual_count(s, ob), m0 + 1);
    std::vector<double> r(static_cast<std::size_t>(m0 + 1));
    const ScenarioScore sc = score_run(s, res, ob, r.data());
    EXPECT_EQ(sc.max_real_at_start, e);
    const double want = 0.5 * std::max(0.0, e + margin);
    EXPECT_EQ(r.back(), want) << "margin " << margin;
    EXPECT_NEAR(sc.penalty_cost, 0.5 * want * want, 1e-15);
  }
}

// --- exact gradients on the elastic plant (the stability row, the fallback) ---------------------

// A short adaptive rig problem with the stability penalty, by sensitivities: the rig example's
// settings (studies/tune_rig_common.toml: §10's plant with the feedforwards, §11's gains and
// layout), a small manoeuvre of `duration` over `horizon`, two training runs (W, level).
std::string rig_adaptive_study(const std::string& name, const std::string& horizon,
                               const std::string& duration, const std::string& sweep) {
  return rig_study_head(name) + R"(goal = [0.6, 1.1, 1.0, 0.005, 0.01, 0.02]
duration = )" +
         duration + "\n" + kRigGaitLoads + R"([plant]
kind = "elastic"
EA = 1.0e4
beta = 2e-3
t_floor = 20.0
omega_t = 60.0
omega_w = 150.0
zeta = 0.9
trolley_feedforward = true
winch_feedforward = true
[controller]
kind = "adaptive"
layout = "paper18"
kd = { attitude = 8.0 }
[controller.adaptation_rate]
mass = 10.0
torque = 20.0
inertia = 0.1
)" + kRigInitialEstimate +
         rig_study_tail(horizon, sweep);
}

const std::string kRigSensTune = R"([tune]
name = "rig_sens"
study = "train.toml"
validation = "valid.toml"
rtol = 1e-8
gradient = "sensitivities"
max_iterations = 1
output = "tuned.toml"

)" + kRigLambdaKd + R"(
[[tune.variable]]
key = "controller.adaptation_rate.force"
lower = 10.0
upper = 1e5
log = true
start = 1000.0

)" + kRigObjective + R"(stability_weight = 0.1
stability_margin = 4.0
)";

TuneSpec rig_sens_spec(const std::string& name, const std::string& horizon = "0.3",
                       const std::string& duration = "0.3") {
  const fs::path dir = tuner_dir(name);
  std::ofstream(dir / "train.toml") << rig_adaptive_study(
      "rig_train", horizon, duration, "[[600.0, 0.1, 270.0], [1100.0, 0.2, 495.0]]");
  std::ofstream(dir / "valid.toml")
      << rig_adaptive_study("rig_valid", horizon, duration, "[[900.0, 0.15, 405.0]]");
  std::ofstream(dir / "tune.toml") << kRigSensTune;
  return load_tune((dir / "tune.toml").string());
}

// The stability residual's row of the Jacobian that the analytic cost function gives Ceres
// (residuals_and_jacobian, the last row: stability_jacobian_row, central differences of the
// eigenvalues at t = 0 at difference_step d) against an independent central difference of
// the residual at half that step (elastic_stability_at_start on the scenario with the gains
// set through the field table), within the difference's own error |CD(d) - CD(d/2)| plus the
// eigenvalues' noise over the step. The margin (4 /s) puts the hinge on (max Re(eig) ~ -2.4 /s).
TEST(TunerRig, StabilityRowOfTheAnalyticJacobianIsTheCentralDifferenceAtTheTunersStep) {
  const TuneSpec spec = rig_sens_spec("stab_row", "0.4", "0.4");
  ASSERT_EQ(spec.gradient, TuneGradient::sensitivities);
  const int nv = static_cast<int>(spec.variables.size());
  const Scenario& s0 = spec.training.runs[0].scenario;
  const int m = residual_count(s0, spec.objective);
  std::vector<double> gains;
  for (const TuneVariable& v : spec.variables) gains.push_back(v.start);
  std::vector<double> r(static_cast<std::size_t>(m)), jac(static_cast<std::size_t>(m) * nv);
  const ScenarioScore sc = residuals_and_jacobian(spec, 0, gains, r.data(), jac.data());
  ASSERT_EQ(sc.status, RunStatus::ok) << sc.message;
  ASSERT_TRUE(sc.jacobian_fallback.empty()) << sc.jacobian_fallback;
  ASSERT_GT(r[static_cast<std::size_t>(m - 1)], 0.0) << "the stability hinge should be active";

  // the residual, independently: the training scenario with the gains set, its eigenvalues
  const auto residual = [&](const std::vector<double>& x) {
    Scenario s = s0;
    std::vector<double> g(x.size());
    for (std::size_t j = 0; j < x.size(); ++j) g[j] = std::exp(x[j]);
    spec.parameters().set(s, g);
    return spec.objective.stability_weight *
           std::max(0.0, elastic_stability_at_start(s).max_real_servos +
                             spec.objective.stability_margin);
  };
  std::vector<double> x;
  for (double g : gains) x.push_back(std::log(g));
  EXPECT_NEAR(residual(x), r[static_cast<std::size_t>(m - 1)], 1e-14);
  // the eigenvalues' noise (the linearisation's controller rows are forward differences): the
  // second difference of the residual at steps far below d, where the smooth part is ~1e-18
  double noise = 0.0;
  const double r_x = residual(x);
  for (int k = 1; k <= 4; ++k) {
    std::vector<double> xp = x, xm = x;
    for (std::size_t j = 0; j < x.size(); ++j) xp[j] += k * 1e-9, xm[j] -= k * 1e-9;
    noise = std::max(noise, std::abs(residual(xp) + residual(xm) - 2 * r_x));
  }
  std::printf("stability residual %.9e, noise %.2e\n", r_x, noise);
  double largest = 0.0;
  for (int j = 0; j < nv; ++j) {
    const double d = difference_step(spec.variables[j], x[j], spec.relative_step);
    ASSERT_EQ(d, spec.relative_step) << "a log variable's step";
    const auto cd = [&](double h) {
      std::vector<double> xp = x, xm = x;
      xp[j] += h;
      xm[j] -= h;
      return (residual(xp) - residual(xm)) / (2 * h);
    };
    const double a = jac[static_cast<std::size_t>(m - 1) * nv + j];
    const double c1 = cd(d), c2 = cd(d / 2);
    std::printf("%-34s stability row %.9e  CD(d) %.9e  CD(d/2) %.9e  noise/d %.2e\n",
                spec.variables[j].key.c_str(), a, c1, c2, noise / d);
    // The row is the central difference at the tuner's step of the right variable, in x = log g
    // (a row at another step, of another variable or without the log scaling differs by far
    // more than the eigenvalues' noise)...
    EXPECT_LE(std::abs(a - c1), 2 * noise / d) << spec.variables[j].key;
    // ...and at that step the difference is the derivative within its own truncation error,
    // estimated by halving (CD(d) - CD(d/2) is 3/4 of CD(d)'s error for a smooth residual).
    EXPECT_LE(std::abs(c1 - c2), 0.01 * std::abs(c2) + 2 * noise / d) << spec.variables[j].key;
    largest = std::max(largest, std::abs(a));
  }
  // not trivially zero: the penalty depends on the gains
  EXPECT_GT(largest, 1e3 * noise / spec.relative_step);
}

// The elastic plant's sensitivities through the tuner (adaptive law, the tuner's settings: no
// error control on the sensitivities, staggered corrector): every entry of the analytic Jacobian
// of one rig run's residuals (but the stability row) against a central difference of the
// same residuals at h/2, within |CD(h) - CD(h/2)| + the residuals' integration noise over the
// step. The run passes the plant's stop time T_f (1.0 s of 1.2 s) and two roots of the travel
// clamp of trolley 3's command, and nothing the sensitivities are not validated through (no
// fallback).
TEST(TunerSensitivities, ElasticAdaptiveJacobianMatchesCentralDifferencesOfTheSameResiduals) {
  TuneSpec spec = rig_sens_spec("elastic_jac", "1.2", "1.0");
  spec.objective.tension_min = 100.0;  // the slack hinge active on part of the run (63 .. 267 N)
  // started off the reference, so that the errors are well above the integration noise
  for (RunSpec& run : spec.training.runs)
    run.scenario.initial.pose_offset << 0.005, -0.0025, 0.004, 0.0025, -0.005, 0.0075;
  const int nv = static_cast<int>(spec.variables.size());
  const int m = residual_count(spec.training.runs[0].scenario, spec.objective);
  std::vector<double> gains;
  for (const TuneVariable& v : spec.variables) gains.push_back(std::exp(std::log(v.start)));
  std::vector<double> r(static_cast<std::size_t>(m)), r0(static_cast<std::size_t>(m)),
      jac(static_cast<std::size_t>(m) * nv);
  const ScenarioScore sc = residuals_and_jacobian(spec, 0, gains, r.data(), jac.data());
  ASSERT_EQ(sc.status, RunStatus::ok) << sc.message;
  ASSERT_TRUE(sc.jacobian_fallback.empty()) << sc.jacobian_fallback;
  {
    // what the run passes: the unrealisable witness's roots (lambda_3* leaving and re-entering
    // its travel: the clamp, which sensitivity_unvalidated accepts on this test's evidence)
    const Scenario s = resolve_runs(spec.training, spec.variables, gains, spec.rtol)[0].scenario;
    std::vector<std::string> keys;
    for (const TuneVariable& v : spec.variables) keys.push_back(v.key);
    SensitivityResult::Settings set;
    set.error_control = false;
    set.staggered = true;
    const SensitivityResult sr = simulate_sensitivities(s, keys, {}, set);
    int clamp_roots = 0;
    for (const auto& e : sr.events) {
      std::printf("root t %.6f %s\n", e.t, e.witness.c_str());
      clamp_roots += e.witness.find("unrealisable") != std::string::npos;
    }
    EXPECT_GE(clamp_roots, 1) << "the run should pass the travel clamp of a trolley command";
  }
  residuals_and_jacobian(spec, 0, gains, r0.data(), nullptr);
  double rmax = 0.0;
  for (int i = 0; i < m; ++i) rmax = std::max(rmax, std::abs(r0[i]));
  for (int i = 0; i < m; ++i) ASSERT_NEAR(r[i], r0[i], 1e-6 * rmax) << "residual " << i;
  int hinges = 0;
  for (int i = 0; i + 1 < m; ++i)
    if (i % 6 >= 2 && i % 6 <= 4 && r[i] > 0) ++hinges;
  std::printf("tension %.1f .. %.1f N, %d active tension hinges\n", sc.min_tension, sc.max_tension,
              hinges);
  EXPECT_GT(hinges, 0);
  // noise floor per residual kind: the run's rtol (1e-8) times the residual's scale
  const double scale = 1.0 / std::sqrt((m - 1) / 6.0);
  // (a rope's tension is EA/L times a difference of lengths: its noise is ~rtol EA,
  // docs/tuning.md, "The elastic plant")
  const double ea = spec.training.runs[0].scenario.plant.elastic.ea.maxCoeff();
  const double rtol = spec.rtol;
  const double noise[6] = {rtol * spec.objective.position_weight * scale * 3.0,
                           rtol * spec.objective.attitude_weight * scale * 1.0,
                           rtol * spec.objective.tension_weight * scale * ea,
                           rtol * spec.objective.tension_weight * scale * ea,
                           rtol * spec.objective.tension_weight * scale * ea,
                           0.0};
  const auto cd = [&](int j, double h) { return residual_difference(spec, gains, j, h, m); };
  for (int j = 0; j < nv; ++j) {
    const double h = 2e-3;
    const std::vector<double> d1 = cd(j, h), d2 = cd(j, h / 2);
    double worst = 0.0, signal = 0.0;
    int at = 0;
    // the last row, the stability residual, is itself a central difference (difference_step):
    // TunerRig.StabilityRowOfTheAnalyticJacobian... tests it
    for (int i = 0; i + 1 < m; ++i) {
      const double a = jac[static_cast<std::size_t>(i) * nv + j];
      const double floor = noise[i % 6] / (h / 2);
      const double est = std::abs(d1[i] - d2[i]) + floor + 1e-300;
      if (std::abs(a - d2[i]) / est > worst) at = i;
      worst = std::max(worst, std::abs(a - d2[i]) / est);
      if (floor > 0) signal = std::max(signal, std::abs(a) / floor);
    }
    std::printf(
        "%-34s worst |J - CD| / (CD error) %.3f at residual %d (J %.6e, CD %.6e, %.6e); "
        "max |J| %.0f x the noise floor\n",
        spec.variables[j].key.c_str(), worst, at, jac[static_cast<std::size_t>(at) * nv + j],
        d1[at], d2[at], signal);
    EXPECT_GT(signal, 100.0) << spec.variables[j].key;
    EXPECT_LE(worst, 1.0) << spec.variables[j].key;
  }
}

// A sensitivity run that fails where the plain run does not is no failure of the gains: the block
// falls back to central differences of the plain run's residuals, with the reason. Here the
// sensitivities are in the error test (tune.sensitivity_error_control = true), so run 0 takes
// more steps with them (2179 against 1706 in all at the tuning rtol 1e-8, measured), and
// solver.max_steps = 2000 stops the sensitivity run but not the plain one (both asserted).
TEST(TunerSensitivities, SensitivityRunFailingWhereThePlainRunDoesNotFallsBack) {
  TuneSpec spec = rig_sens_spec("sens_fails");
  spec.sensitivity_error_control = true;
  spec.training.runs[0].scenario.solver.max_steps = 2000;
  const int nv = static_cast<int>(spec.variables.size());
  std::vector<double> gains;
  std::vector<std::string> keys;
  for (const TuneVariable& v : spec.variables) gains.push_back(v.start), keys.push_back(v.key);
  {
    const Scenario s = resolve_runs(spec.training, spec.variables, gains, spec.rtol)[0].scenario;
    ASSERT_EQ(simulate(s).summary.status, RunStatus::ok) << "the premise: the plain run passes";
    ASSERT_EQ(simulate_sensitivities(s, keys, {}, {true, true}).run.summary.status,
              RunStatus::solver_failure)
        << "the premise: the sensitivity run fails";
  }
  const int m = residual_count(spec.training.runs[0].scenario, spec.objective);
  std::vector<double> r(static_cast<std::size_t>(m)), jac(static_cast<std::size_t>(m) * nv);
  const ScenarioScore sc = residuals_and_jacobian(spec, 0, gains, r.data(), jac.data());
  ASSERT_EQ(sc.status, RunStatus::ok) << sc.message;
  EXPECT_EQ(sc.jacobian_fallback.rfind("the sensitivity run failed (", 0), 0u)
      << sc.jacobian_fallback;
  EXPECT_NE(sc.jacobian_fallback.find("max_steps"), std::string::npos) << sc.jacobian_fallback;
  // exactly a block known to fall back: central differences of the plain run's residuals
  std::vector<double> r_ref(r.size()), jac_ref(jac.size());
  PlainRunAtGains known;
  known.residuals.resize(r.size());
  known.score = residuals_and_jacobian(spec, 0, gains, known.residuals.data(), nullptr);
  known.score.plain_unvalidated = "a reason known from elsewhere";
  const ScenarioScore ref =
      residuals_and_jacobian(spec, 0, gains, r_ref.data(), jac_ref.data(), &known);
  ASSERT_EQ(ref.status, RunStatus::ok) << ref.message;
  EXPECT_EQ(r, r_ref);
  EXPECT_EQ(jac, jac_ref);
  double largest = 0.0;
  for (double d : jac) largest = std::max(largest, std::abs(d));
  EXPECT_GT(largest, 0.0);
}

// A run that passes what the elastic sensitivities are not validated through (a trolley
// arriving at its rail end: run 0, W = 600 N, trolley 1 at its lower end -1 m at t = 0.193 s,
// measured; run 1 arrives nowhere) gets its Jacobian block by central differences of
// its own residuals (central_jacobian at difference_step), the score says why, and the tune report
// counts it ("N of M Jacobian blocks fell back", the reason). The sensitivity run of such a run
// stalls after the arrival (docs/tuning.md): with solver.max_steps lowered it fails, and the
// plain run, which does not, makes it a fallback too.
TEST(TunerSensitivities, RunPassingARailStopFallsBackToCentralDifferencesAndIsCounted) {
  TuneSpec spec = rig_sens_spec("fallback");
  Scenario& s0 = spec.training.runs[0].scenario;
  s0.solver.max_steps = 20000;
  const int nv = static_cast<int>(spec.variables.size());
  const int m = residual_count(s0, spec.objective);
  std::vector<double> gains;
  for (const TuneVariable& v : spec.variables) gains.push_back(v.start);
  std::vector<double> r(static_cast<std::size_t>(m)), jac(static_cast<std::size_t>(m) * nv);
  // the plain run shows the arrival
  const ScenarioScore plain = residuals_and_jacobian(spec, 0, gains, r.data(), nullptr);
  ASSERT_EQ(plain.status, RunStatus::ok) << plain.message;
  EXPECT_NE(plain.plain_unvalidated.find("trolley 1 arrival at its rail end"), std::string::npos)
      << plain.plain_unvalidated;
  // the Jacobian with that plain run known: central differences, no sensitivity run and not
  // the plain run again; the residuals are the plain run's
  const PlainRunAtGains known{plain, r};
  std::vector<double> r_known(r.size(), 0.0);
  const ScenarioScore sc =
      residuals_and_jacobian(spec, 0, gains, r_known.data(), jac.data(), &known);
  ASSERT_EQ(sc.status, RunStatus::ok) << sc.message;
  EXPECT_EQ(sc.jacobian_fallback, plain.plain_unvalidated);
  EXPECT_EQ(sc.simulations, 2 * nv);
  EXPECT_EQ(r_known, r);
  std::vector<double> x;
  for (double g : gains) x.push_back(std::log(g));
  double largest = 0.0;
  for (int j = 0; j < nv; ++j) {
    const double d = difference_step(spec.variables[j], x[j], spec.relative_step);
    std::vector<double> xp = x, xm = x, ru(m), rd(m);
    xp[j] += d;
    xm[j] -= d;
    std::vector<double> up, down;
    for (int k = 0; k < nv; ++k) up.push_back(std::exp(xp[k])), down.push_back(std::exp(xm[k]));
    residuals_and_jacobian(spec, 0, up, ru.data(), nullptr);
    residuals_and_jacobian(spec, 0, down, rd.data(), nullptr);
    for (int i = 0; i < m; ++i) {
      const double want = (ru[i] - rd[i]) / (2 * d);
      EXPECT_EQ(jac[static_cast<std::size_t>(i) * nv + j], want) << "residual " << i << " x" << j;
      largest = std::max(largest, std::abs(want));
    }
  }
  EXPECT_GT(largest, 0.0);
  // without it: the sensitivity run says it (or fails), and the block falls back all the same
  const ScenarioScore sc2 = residuals_and_jacobian(spec, 0, gains, r.data(), jac.data());
  std::printf("without the plain run's reason: %s\n", sc2.jacobian_fallback.c_str());
  EXPECT_EQ(sc2.status, RunStatus::ok) << sc2.message;
  EXPECT_FALSE(sc2.jacobian_fallback.empty());
  // the second run passes no such event: its block is the sensitivities'
  const ScenarioScore sc1 = residuals_and_jacobian(spec, 1, gains, r.data(), jac.data());
  EXPECT_TRUE(sc1.jacobian_fallback.empty()) << sc1.jacobian_fallback;

  // the tune report counts the fallbacks and names the reason
  TuneOptions opt;
  opt.threads = 2;
  const TuneReport rep = tune(spec, opt);
  const std::string text = rep.text(spec);
  if (std::getenv("WIRESIM_TUNER_PRINT")) std::puts(text.c_str());
  EXPECT_GT(rep.fallbacks_search.evaluations, 0);
  EXPECT_GT(rep.fallbacks_search.fallbacks, 0);
  EXPECT_LT(rep.fallbacks_search.fallbacks, rep.fallbacks_search.evaluations)
      << "only the shortened-rail run falls back";
  // the start comparison and the KKT check at the end: one block per run each
  EXPECT_EQ(rep.fallbacks_checks.evaluations, 4);
  EXPECT_GE(rep.fallbacks_checks.fallbacks, 1);
  EXPECT_LE(rep.fallbacks_checks.fallbacks, 2);
  EXPECT_NE(text.find("Jacobian blocks fell back to central differences, because:"),
            std::string::npos)
      << text;
}

}  // namespace
}  // namespace wiresim

#endif  // WIRESIM_HAVE_TUNER
