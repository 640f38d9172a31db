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
#include <string>

#include "wiresim/simulation.hpp"
#include "wiresim/study.hpp"
#include "wiresim/tuner.hpp"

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

/// A scratch directory holding train.toml, valid.toml and the tuning file.
fs::path scratch(const std::string& name, const std::string& tune = kTune,
                 const std::string& train = kTrainStudy) {
  const fs::path dir = fs::temp_directory_path() / ("wiresim_tuner_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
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
  const auto cd = [&](int j, double h) {
    std::vector<double> up = gains, down = gains, ru(m), rd(m), d(m);
    up[j] = gains[j] * std::exp(h);
    down[j] = gains[j] * std::exp(-h);
    residuals_and_jacobian(spec, 0, up, ru.data(), nullptr);
    residuals_and_jacobian(spec, 0, down, rd.data(), nullptr);
    for (int i = 0; i < m; ++i) d[i] = (ru[i] - rd[i]) / (2 * h);
    return d;
  };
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
  const fs::path dir = fs::temp_directory_path() / "wiresim_tuner_planted";
  fs::remove_all(dir);
  fs::create_directories(dir);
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

}  // namespace
}  // namespace wiresim

#endif  // WIRESIM_HAVE_TUNER
