// Monte Carlo studies: [[sample]] tables crossed with sweeps, paired and keyed draws, invalid
// draws recorded with their reason, bad tables refused with file, key and line, the draws at
// 1 and 2 threads, and the per-point statistics.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "wiresim/batch.hpp"
#include "wiresim/controller.hpp"
#include "wiresim/dynamics.hpp"
#include "wiresim/elastic.hpp"
#include "wiresim/ideal_plant.hpp"
#include "wiresim/monte_carlo.hpp"
#include "wiresim/results_file.hpp"
#include "wiresim/rotation.hpp"
#include "wiresim/sampling.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/study.hpp"

namespace fs = std::filesystem;

namespace wiresim {
namespace {

// Lines: [monte_carlo] at 10, the first [[sample]] at 14, the second at 19, [[sweep]] at 24.
const char* kHead = R"([study]
name = "mc"
[reference]
start = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]
goal = [1.0, 1.5, 1.0, 0.02, 0.05, 0.1]
duration = 1.0
[solver]
horizon = 1.0

[monte_carlo]
samples = 4
seed = 7

[[sample]]
key = "body.mass"
distribution = "normal"
mean = 8.0
sd = 1.0
)";

std::string study_text(const std::string& second_sample, const std::string& extra = "") {
  return std::string(kHead) + second_sample + R"(
[[sweep]]
key = "controller.kind"
values = ["adaptive", "robust"]
)" + extra;
}

const std::string kWeight = R"(
[[sample]]
key = "loads.body_weight"
distribution = "truncated_normal"
mean = 700.0
sd = 150.0
low = 400.0
)";

TEST(MonteCarlo, EverySweepPointTimesNSamplesWithPairedKeyedDraws) {
  const Study s = load_study_text(study_text(kWeight), "mc.toml");
  ASSERT_TRUE(s.monte_carlo.enabled);
  ASSERT_EQ(s.runs.size(), 8u);  // 2 points x 4 samples, samples innermost
  const sampling::Sampler direct(7, 4, false, s.monte_carlo.keys);
  for (const RunSpec& r : s.runs) {
    EXPECT_EQ(r.point, r.index / 4);
    EXPECT_EQ(r.sample, r.index % 4);
    ASSERT_EQ(r.draws.size(), 2u);
    // Keyed on (seed, sample, key): the same body at both points, and the Sampler's value.
    EXPECT_EQ(r.draws, s.runs[r.sample].draws);
    EXPECT_EQ(r.draws[0], direct.draw(r.sample, 0));
    EXPECT_EQ(r.draws[1], direct.draw(r.sample, 1));
    // The scenario holds the draws; the recorded text reads back to the same double.
    EXPECT_EQ(r.scenario.body.mass, r.draws[0]);
    EXPECT_EQ(r.scenario.loads.body_weight, r.draws[1]);
    ASSERT_EQ(r.swept.size(), 3u);
    EXPECT_EQ(r.swept[1].first, "body.mass");
    EXPECT_EQ(std::strtod(r.swept[1].second.c_str(), nullptr), r.draws[0]);
    EXPECT_GE(r.draws[1], 400.0);  // the truncation
    EXPECT_TRUE(r.invalid.empty());
  }
  EXPECT_EQ(s.swept_keys,
            (std::vector<std::string>{"controller.kind", "body.mass", "loads.body_weight"}));
  // Another seed changes every draw; the same text reproduces them.
  std::string other = study_text(kWeight);
  other.replace(other.find("seed = 7"), 8, "seed = 8");
  const Study s8 = load_study_text(other, "mc.toml");
  const Study s7 = load_study_text(study_text(kWeight), "mc.toml");
  for (std::size_t i = 0; i < s.runs.size(); ++i) {
    EXPECT_EQ(s7.runs[i].draws, s.runs[i].draws);
    EXPECT_NE(s8.runs[i].draws[0], s.runs[i].draws[0]);
    EXPECT_NE(s8.runs[i].draws[1], s.runs[i].draws[1]);
  }
}

TEST(MonteCarlo, InvalidDrawIsAnInvalidRunWithTheLoadersReasonNeverRedrawn) {
  std::string text = study_text("");
  text.replace(text.find("samples = 4"), 11, "samples = 40");
  text.replace(text.find("sd = 1.0"), 8, "sd = 8.0");  // N(8, 8²): P(mass <= 0) = 16 %
  const Study s = load_study_text(text, "mc.toml");
  int negative = 0, invalid = 0;
  for (const RunSpec& r : s.runs) {
    negative += r.draws[0] <= 0.0;
    if (!r.invalid.empty()) {
      ++invalid;
      EXPECT_LE(r.draws[0], 0.0);
      EXPECT_NE(r.invalid.find("body.mass"), std::string::npos) << r.invalid;
      EXPECT_NE(r.invalid.find("must be > 0"), std::string::npos) << r.invalid;
      EXPECT_EQ(r.scenario.body.mass, s.base.body.mass);  // the point's scenario, no draws
    }
  }
  EXPECT_GT(negative, 0) << "the test needs some negative draws";
  EXPECT_EQ(invalid, negative);

  // The batch records them as invalid runs, with the reason; the others run.
  const fs::path dir = fs::path(::testing::TempDir()) / ("wiresim_mc_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  BatchOptions opt;
  opt.output = (dir / "mc.h5").string();
  opt.threads = 2;
  const BatchReport rep = run_study(s, opt);
  ASSERT_EQ(rep.summaries.size(), s.runs.size());
  int recorded = 0;
  for (std::size_t i = 0; i < s.runs.size(); ++i) {
    const bool bad = !s.runs[i].invalid.empty();
    EXPECT_EQ(rep.summaries[i].status == RunStatus::invalid, bad) << s.runs[i].id;
    if (bad) {
      EXPECT_EQ(rep.summaries[i].message, s.runs[i].invalid);
      ++recorded;
    }
  }
  EXPECT_EQ(recorded, invalid);
  // And the per-point statistics count them apart.
  const auto stats = monte_carlo_statistics(s, rep.summaries);
  ASSERT_EQ(stats.size(), 2u);
  EXPECT_EQ(stats[0].invalid + stats[1].invalid, invalid);
  EXPECT_EQ(stats[0].limits[0].runs, 40 - stats[0].invalid);
  fs::remove_all(dir);
}

StudyError error_of(const std::string& text) {
  try {
    load_study_text(text, "bad.toml");
  } catch (const StudyError& e) {
    return e;
  }
  ADD_FAILURE() << "expected a StudyError for:\n" << text;
  return StudyError("", 0, 0, "", "no error");
}

void expect_error(const std::string& text, int line, const std::string& key,
                  const std::string& part) {
  const StudyError e = error_of(text);
  EXPECT_EQ(e.file(), "bad.toml") << e.what();
  EXPECT_EQ(e.line(), line) << e.what();
  EXPECT_EQ(e.key(), key) << e.what();
  EXPECT_NE(std::string(e.what()).find(part), std::string::npos)
      << "message: " << e.what() << "\nexpected to contain: " << part;
}

TEST(MonteCarlo, BadSampleTablesAreRefusedWithFileKeyAndLine) {
  auto second = [](const std::string& body) { return "\n[[sample]]\n" + body; };
  // The second [[sample]] starts at line 20 (its key line 21, then 22, 23, ...).
  expect_error(study_text(second("key = \"body.mas\"\ndistribution = \"normal\"\n")), 21,
               "sample[1].key", "'body.mas' is not a study key; did you mean 'body.mass'?");
  expect_error(study_text(second("key = \"loads.body_weight\"\ndistribution = \"gauss\"\n")), 22,
               "sample[1].distribution", "unknown distribution 'gauss'; one of: uniform");
  expect_error(
      study_text(second("key = \"loads.body_weight\"\ndistribution = \"normal\"\nmean = 1.0\n")),
      20, "sample[1].sd", "missing required key 'sample[1].sd'");
  expect_error(study_text(second("key = \"loads.body_weight\"\ndistribution = \"normal\"\n"
                                 "mean = 1.0\nsd = 2.0\nlow = 0.0\n")),
               25, "sample[1].low", "is not a parameter of a normal distribution");
  expect_error(study_text(second("key = \"loads.body_weight\"\ndistribution = \"uniform\"\n"
                                 "low = 5.0\nhigh = 1.0\n")),
               20, "sample[1]", "low must be less than high");
  expect_error(study_text(second("key = \"loads.body_weight\"\ndistribution = \"normal\"\n"
                                 "mean = 1.0\nsd = -2.0\n")),
               20, "sample[1]", "sd must be positive");
  expect_error(study_text(second("key = \"body.mass\"\ndistribution = \"normal\"\n"
                                 "mean = 1.0\nsd = 2.0\n")),
               21, "sample[1].key", "'body.mass' is sampled twice");
  expect_error(study_text(second("key = \"controller.kind\"\ndistribution = \"normal\"\n"
                                 "mean = 1.0\nsd = 2.0\n")),
               21, "sample[1].key", "does not hold a number");
  expect_error(study_text(second("key = \"body.inertia\"\ndistribution = \"normal\"\n"
                                 "mean = 1.0\nsd = 2.0\n")),
               21, "sample[1].key",
               "is a matrix; a [[sample]] draws one real number per run: "
               "sample its entries body.inertia_xx, _yy, _zz, _xy, _xz, _yz");
  expect_error(study_text(second("key = \"study.name\"\ndistribution = \"normal\"\n"
                                 "mean = 1.0\nsd = 2.0\n")),
               21, "sample[1].key", "cannot be sampled");
  // A key both swept and sampled.
  std::string swept = study_text("");
  swept.replace(swept.find("\"body.mass\""), 11, "\"controller.kind\"");
  expect_error(swept, 15, "sample[0].key", "does not hold a number");
  std::string both = study_text("", "[[sweep]]\nkey = \"body.mass\"\nvalues = [1.0, 2.0]\n");
  expect_error(both, 15, "sample[0].key", "is swept by sweep[");
  // [monte_carlo] itself.
  std::string no_seed = study_text("");
  no_seed.erase(no_seed.find("seed = 7\n"), 9);
  expect_error(no_seed, 10, "monte_carlo.seed", "missing required key 'monte_carlo.seed'");
  std::string zero = study_text("");
  zero.replace(zero.find("samples = 4"), 11, "samples = 0");
  expect_error(zero, 11, "monte_carlo.samples", "must be in [1, 100000], found 0");
  std::string no_table = study_text("");
  no_table.erase(no_table.find("[monte_carlo]"),
                 std::string("[monte_carlo]\nsamples = 4\nseed = 7\n").size());
  expect_error(no_table, 11, "monte_carlo", "[[sample]] tables need a [monte_carlo] table");
  expect_error(std::string(kHead).substr(0, std::string(kHead).find("[[sample]]")), 10,
               "monte_carlo", "has no [[sample]] tables");
}

TEST(MonteCarlo, DrawsAndFilesAreTheSameAtOneAndTwoThreads) {
  const Study s = load_study_text(study_text(kWeight), "mc.toml");
  const fs::path dir = fs::path(::testing::TempDir()) / ("wiresim_mct_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  BatchOptions one, two;
  one.output = (dir / "one.h5").string();
  one.threads = 1;
  two.output = (dir / "two.h5").string();
  two.threads = 2;
  run_study(s, one);
  run_study(s, two);
  const StudyFileContents a = read_study_file(one.output), b = read_study_file(two.output);
  ASSERT_EQ(a.swept.size(), s.runs.size());
  EXPECT_EQ(a.swept, b.swept);  // the drawn values as recorded
  for (std::size_t i = 0; i < s.runs.size(); ++i) {
    EXPECT_EQ(a.runs[i].metrics.rms_position, b.runs[i].metrics.rms_position);
    EXPECT_EQ(std::strtod(a.swept[i][1].second.c_str(), nullptr), s.runs[i].draws[0]);
  }
  fs::remove_all(dir);
}

TEST(MonteCarlo, StatisticsCountEachLimitOverSimulatedRunsAndErrorsOverOkRuns) {
  std::string text = study_text("");
  text.replace(text.find("samples = 4"), 11, "samples = 20");
  const Study s = load_study_text(text, "mc.toml");
  std::vector<RunSummary> sums(s.runs.size());
  for (std::size_t i = 0; i < sums.size(); ++i) {
    sums[i].metrics.rms_position = 0.001 * static_cast<double>(i % 20);  // 0 .. 0.019
    if (i < 20) {  // point 0: 3 slack, 1 trolley stop, 2 pitch guard, 1 invalid
      if (i < 3) sums[i].assumptions.wires_pulling = false;
      if (i == 3) sums[i].assumptions.trolleys_on_rails = false;
      if (i == 4 || i == 5) sums[i].status = RunStatus::pitch_guard;
      if (i == 6) sums[i].status = RunStatus::invalid;
    }
  }
  const auto stats = monte_carlo_statistics(s, sums);
  ASSERT_EQ(stats.size(), 2u);
  const PointStatistics& p0 = stats[0];
  EXPECT_EQ(p0.swept,
            (std::vector<std::pair<std::string, std::string>>{{"controller.kind", "adaptive"}}));
  EXPECT_EQ(p0.samples, 20);
  EXPECT_EQ(p0.invalid, 1);
  EXPECT_EQ(p0.failed, 2);
  EXPECT_EQ(p0.ok, 17);
  ASSERT_EQ(p0.limits.size(), 6u);
  EXPECT_EQ(p0.limits[0].name, "slack");
  EXPECT_EQ(p0.limits[0].broken, 3);
  EXPECT_EQ(p0.limits[0].runs, 19);
  EXPECT_EQ(p0.limits[0].wilson.upper, sampling::wilson_interval(3, 19).upper);
  EXPECT_EQ(p0.limits[0].clopper_pearson.lower, sampling::clopper_pearson_interval(3, 19).lower);
  EXPECT_EQ(p0.limits[1].broken, 1);
  EXPECT_EQ(p0.limits[2].name, "clipped");
  EXPECT_EQ(p0.limits[2].broken, 0);  // ideal-plant summaries: no rig figures
  EXPECT_EQ(p0.limits[3].name, "pitch_guard");
  EXPECT_EQ(p0.limits[3].broken, 2);
  EXPECT_EQ(p0.limits[4].name, "plant_limit");
  EXPECT_EQ(p0.limits[4].broken, 0);
  EXPECT_EQ(p0.limits[5].name, "failed");
  EXPECT_EQ(p0.limits[5].broken, 2);  // the two pitch_guard runs
  EXPECT_EQ(p0.limits[5].runs, 19);
  // Errors over the 17 ok runs: rms_position 0, 0.001, 0.002, 0.003, 0.007, ..., 0.019.
  const ErrorStatistics& e = p0.errors[0];
  EXPECT_EQ(e.name, "rms_position");
  EXPECT_EQ(e.runs, 17);
  EXPECT_NEAR(e.mean, (0.19 - 0.004 - 0.005 - 0.006) / 17, 1e-15);
  EXPECT_NEAR(e.quantiles[2], 0.011, 1e-15);  // the median, 9th of 17
  EXPECT_EQ(e.max, 0.019);
  // Point 1: nothing broken, a nonzero upper bound all the same.
  EXPECT_EQ(stats[1].limits[0].broken, 0);
  EXPECT_EQ(stats[1].limits[0].wilson.lower, 0.0);
  EXPECT_GT(stats[1].limits[0].wilson.upper, 0.1);
}

// The elastic plant's limits are what the rig did (RunSummary::rig): its wires cannot push and
// its trolleys cannot pass their stops, so the ideal plant's flags never trip there.
TEST(MonteCarlo, OnTheElasticPlantTheLimitsCountWhatTheRigDid) {
  const Study s = load_study_text(study_text(kWeight), "mc.toml");
  std::vector<RunSummary> sums(s.runs.size());
  for (auto& r : sums) r.rig.present = true;
  sums[0].rig.slack_events[1] = 2;  // wire 2 went slack twice
  sums[1].rig.arrivals[0] = 1;      // trolley 1 reached a stop
  sums[2].rig.clipped_intervals[2] = 1;
  sums[2].rig.clipped_time[2] = 0.01;
  sums[3].status = RunStatus::plant_limit;
  const auto stats = monte_carlo_statistics(s, sums);
  const auto& l = stats[0].limits;
  EXPECT_EQ(l[0].broken, 1);  // slack
  EXPECT_EQ(l[1].broken, 1);  // stop
  EXPECT_EQ(l[2].broken, 1);  // clipped
  EXPECT_EQ(l[3].broken, 0);  // pitch_guard
  EXPECT_EQ(l[4].broken, 1);  // plant_limit
  EXPECT_EQ(l[5].broken, 1);  // failed
  EXPECT_EQ(l[4].runs, 4);
  EXPECT_EQ(l[4].clopper_pearson.lower, sampling::clopper_pearson_interval(1, 4).lower);
  for (const auto& x : stats[1].limits) EXPECT_EQ(x.broken, 0) << x.name;
}

// A draw of body.inertia_zz above J_xx + J_yy = 0.45 breaks the triangle inequality: an invalid
// run with the loader's reason, at every sweep point (paired), never redrawn.
TEST(MonteCarlo, InvalidInertiaDrawIsAnInvalidRunWithItsReason) {
  std::string text = study_text("");
  text.replace(text.find("samples = 4"), 11, "samples = 40");
  text.replace(text.find("\"body.mass\""), 11, "\"body.inertia_zz\"");
  text.replace(text.find("mean = 8.0"), 10, "mean = 0.45");
  text.replace(text.find("sd = 1.0"), 8, "sd = 0.05");
  const Study s = load_study_text(text, "mc.toml");
  const sampling::Sampler direct(7, 40, false, s.monte_carlo.keys);
  int broken = 0, invalid = 0;
  for (const RunSpec& r : s.runs) {
    const double zz = r.draws[0];
    EXPECT_EQ(zz, direct.draw(r.sample, 0));  // the keyed draw itself: nothing redrawn
    ASSERT_GT(std::abs(zz - 0.45), 1e-9) << "a draw on the boundary would make the test unsafe";
    const bool breaks = zz > 0.45;
    broken += breaks;
    EXPECT_EQ(r.invalid.empty(), !breaks) << r.id << ": zz = " << zz << ": " << r.invalid;
    // Paired: sample j is invalid at both points or at neither.
    EXPECT_EQ(r.invalid.empty(), s.runs[r.sample].invalid.empty());
    if (breaks) {
      ++invalid;
      EXPECT_EQ(r.invalid.rfind("mc.toml:14:", 0), 0u) << r.invalid;  // its [[sample]] table
      for (const char* part : {"key 'body.inertia_zz'", "breaks the triangle inequality",
                               "J0 set by body.inertia_zz", "(drawn by sample[0]: sample "})
        EXPECT_NE(r.invalid.find(part), std::string::npos) << r.invalid;
      EXPECT_NE(r.invalid.find(toml_float_text(zz) + " > 0.225 + 0.225"), std::string::npos)
          << r.invalid;
      EXPECT_EQ(r.scenario.body.inertia(2, 2), 0.45);  // the point's scenario, no draws
    } else {
      EXPECT_EQ(r.scenario.body.inertia(2, 2), zz);
    }
  }
  EXPECT_GT(broken, 0) << "the test needs draws that break the inequality";
  EXPECT_LT(broken, static_cast<int>(s.runs.size())) << "and draws that do not";
  EXPECT_EQ(invalid, broken);
}

// A sampled inertia element reaches the plant: M(theta) = diag(m I, R J0 R^T) has that entry.
TEST(MonteCarlo, SampledInertiaElementReachesThePlantsMassMatrix) {
  // A sweep over inertia_xx doubles it exactly: M's (3, 3) entry doubles, nothing else moves.
  const Study sw = load_study_text(R"([study]
name = "j"
[[sweep]]
key = "body.inertia_xx"
values = [0.225, 0.45]
)",
                                   "j.toml");
  ASSERT_EQ(sw.runs.size(), 2u);
  auto mass_of = [](const Scenario& sc, const Mat3& rot) {
    const IdealPlant plant(sc);
    return Mat6(plant.inverse_mass_times_gain(rot, Vec6::Ones()).inverse());
  };
  const Mat6 m1 = mass_of(sw.runs[0].scenario, Mat3::Identity());
  const Mat6 m2 = mass_of(sw.runs[1].scenario, Mat3::Identity());
  EXPECT_NEAR(m1(3, 3), 0.225, 1e-15);
  EXPECT_NEAR(m2(3, 3), 2.0 * m1(3, 3), 1e-15);
  Mat6 diff = m2 - m1;
  diff(3, 3) = 0.0;
  EXPECT_LT(diff.cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_EQ(mass_matrix(sw.runs[1].scenario.body, Mat3::Identity())(3, 3), 0.45);

  // Drawn: every valid run's M at a tilted pose is diag(m I, R J0 R^T) with the drawn J_xx.
  std::string text = study_text("");
  text.replace(text.find("\"body.mass\""), 11, "\"body.inertia_xx\"");
  text.replace(text.find("mean = 8.0"), 10, "mean = 0.3");
  text.replace(text.find("sd = 1.0"), 8, "sd = 0.03");
  const Study s = load_study_text(text, "mc.toml");
  const Mat3 rot = rotation_matrix(Vec3(0.1, 0.3, 0.7));
  for (const RunSpec& r : s.runs) {
    ASSERT_TRUE(r.invalid.empty()) << r.invalid;
    const Mat3 j0 = Vec3(r.draws[0], 0.225, 0.45).asDiagonal();
    const Mat6 m = mass_of(r.scenario, rot);
    EXPECT_LT((m.bottomRightCorner<3, 3>() - rot * j0 * rot.transpose()).cwiseAbs().maxCoeff(),
              1e-14);
    EXPECT_LT((m - mass_matrix(r.scenario.body, rot)).cwiseAbs().maxCoeff(), 1e-14);
    EXPECT_NEAR(m(0, 0), 10.0, 1e-13);
  }
}

// The controller's initial estimates p_hat(0) can be sampled: mass, the J0 fraction (of the
// run's own, here sampled, J0; J_yy only upwards: the default J0 is a flat plate) and single axes
// of f_hat_d, tau_hat_d. The paper18 vector is [m, f_x, m, f_y, m, f_z, tau_x, tau_y, tau_z, J0_11
// ... J0_33] (MODEL.md §6).
TEST(MonteCarlo, SampledInitialEstimatesReachTheControllersInitialParameters) {
  std::string text = study_text(R"(
[[sample]]
key = "controller.initial_estimate.inertia_fraction"
distribution = "uniform"
low = 0.25
high = 0.75

[[sample]]
key = "controller.initial_estimate.force_z"
distribution = "normal"
mean = 450.0
sd = 50.0

[[sample]]
key = "body.inertia_yy"
distribution = "uniform"
low = 0.225
high = 0.3

[[sample]]
key = "controller.initial_estimate.torque_x"
distribution = "normal"
mean = 5.0
sd = 1.0
)");
  text.replace(text.find("\"body.mass\""), 11, "\"controller.initial_estimate.mass\"");
  const Study s = load_study_text(text, "mc.toml");
  ASSERT_EQ(s.runs.size(), 8u);
  for (const RunSpec& r : s.runs) {
    ASSERT_TRUE(r.invalid.empty()) << r.invalid;
    const Scenario& sc = r.scenario;
    const Load load(sc.loads, walking_frame(sc.reference.start, sc.reference.goal));
    const ControlLaw law = make_control_law(sc, load);
    ASSERT_EQ(law.initial.size(), 18);
    const double m = r.draws[0], frac = r.draws[1], fz = r.draws[2], jyy = r.draws[3],
                 tx = r.draws[4];
    EXPECT_EQ(law.initial[0], m);
    EXPECT_EQ(law.initial[2], m);
    EXPECT_EQ(law.initial[4], m);
    EXPECT_EQ(law.initial[1], 25.0);  // the other axes keep the group's value
    EXPECT_EQ(law.initial[3], 0.0);
    EXPECT_EQ(law.initial[5], fz);
    EXPECT_EQ(law.initial[6], tx);
    EXPECT_EQ(law.initial[7], 0.0);
    EXPECT_EQ(law.initial[9], frac * 0.225);  // J0_11
    EXPECT_EQ(law.initial[13], frac * jyy);   // J0_22: the run's sampled inertia
    EXPECT_EQ(law.initial[17], frac * 0.45);  // J0_33
    EXPECT_EQ(law.initial[10], 0.0);
  }
}

// studies/monte_carlo.toml: the rig of MODEL.md §11 (elastic plant, its rails, gains and
// boundary layer), >= 1000 runs, two controllers on paired samples, drawing body mass and
// inertia, the controller's initial estimates, cadence and gait level.
const std::string kRigStudy = std::string(WIRESIM_SOURCE_DIR) + "/studies/monte_carlo.toml";

TEST(MonteCarloRig, ShippedStudyIsTheRigWithAtLeast1000PairedRuns) {
  const Study s = load_study(kRigStudy);
  ASSERT_GE(s.runs.size(), 1000u);
  EXPECT_EQ(s.monte_carlo.points, 2);
  std::vector<std::string> keys;
  for (const auto& k : s.monte_carlo.keys) keys.push_back(k.key);
  for (const char* k :
       {"body.mass", "body.inertia_xx", "body.inertia_yy", "body.inertia_zz",
        "controller.initial_estimate.mass", "controller.initial_estimate.inertia_fraction",
        "loads.cadence", "loads.level"})
    EXPECT_NE(std::find(keys.begin(), keys.end(), k), keys.end()) << k;
  const Scenario rig = rig_scenario();
  const Geometry g = rig_geometry();
  const std::size_t n = s.monte_carlo.samples;
  int invalid = 0;
  for (const RunSpec& r : s.runs) {
    const Scenario& sc = r.scenario;
    EXPECT_EQ(sc.plant.kind, PlantKind::elastic);
    EXPECT_EQ(sc.controller.kind, r.point == 0 ? ControllerKind::adaptive : ControllerKind::robust);
    EXPECT_EQ(sc.controller.realisation, SwitchRealisation::boundary_layer);
    EXPECT_EQ(sc.controller.lambda, rig.controller.lambda);
    EXPECT_EQ(sc.controller.kd, rig.controller.kd);
    EXPECT_EQ(sc.controller.eta, rig.controller.eta);
    EXPECT_EQ(sc.controller.boundary_layer, rig.controller.boundary_layer);
    EXPECT_EQ(sc.controller.adaptation_rate.inertia, rig.controller.adaptation_rate.inertia);
    EXPECT_EQ(sc.plant.elastic.ea, rig.plant.elastic.ea);
    EXPECT_EQ(sc.reference.goal, rig.reference.goal);
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR((sc.geometry.rails[i].origin - g.rails[i].origin).norm(), 0.0, 1e-12);
      EXPECT_NEAR((sc.geometry.attachments[i] - g.attachments[i]).norm(), 0.0, 1e-12);
    }
    EXPECT_EQ(r.draws, s.runs[r.sample].draws);  // paired: the same person at both points
    if (r.invalid.empty()) {
      EXPECT_EQ(sc.body.mass, r.draws[0]);
      EXPECT_EQ(sc.body.inertia.diagonal(), Vec3(r.draws[1], r.draws[2], r.draws[3]));
    } else {
      ++invalid;
      const Vec3 d(r.draws[1], r.draws[2], r.draws[3]);
      EXPECT_GT(2.0 * d.maxCoeff(), d.sum()) << "only an impossible J0 is invalid here";
      EXPECT_NE(r.invalid.find("triangle inequality"), std::string::npos) << r.invalid;
    }
  }
  // About 16 % of the bodies break the triangle inequality (the header's estimate).
  EXPECT_GT(invalid, static_cast<int>(0.08 * 2 * n));
  EXPECT_LT(invalid, static_cast<int>(0.25 * 2 * n));
}

// The shipped study at N = 3 (the full one is 1200 rig runs, minutes on this machine; the test
// suite runs this small version): the same file at 1 and 2 threads, and the rig's figures
// survive the run files (the statistics are computed from them).
TEST(MonteCarloRig, SmallVersionOfTheShippedStudyIsTheSameAtOneAndTwoThreads) {
  std::ifstream in(kRigStudy);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto at = text.find("samples = 600");
  ASSERT_NE(at, std::string::npos);
  text.replace(at, 13, "samples = 3");
  const Study s = load_study_text(text, kRigStudy);
  ASSERT_EQ(s.runs.size(), 6u);
  const fs::path dir =
      fs::path(::testing::TempDir()) / ("wiresim_mcrig_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  BatchOptions one, two;
  one.output = (dir / "one.h5").string();
  one.threads = 1;
  two.output = (dir / "two.h5").string();
  two.threads = 2;
  const BatchReport r1 = run_study(s, one);
  run_study(s, two);
  const StudyFileContents a = read_study_file(one.output), b = read_study_file(two.output);
  ASSERT_EQ(a.runs.size(), 6u);
  EXPECT_EQ(a.swept, b.swept);
  for (std::size_t i = 0; i < s.runs.size(); ++i) {
    SCOPED_TRACE(s.runs[i].id);
    EXPECT_EQ(a.runs[i].status, b.runs[i].status);
    if (!s.runs[i].invalid.empty()) {
      // an invalid run measured nothing: its figures are NaN in both files
      EXPECT_TRUE(std::isnan(a.runs[i].metrics.rms_position));
      EXPECT_TRUE(std::isnan(b.runs[i].metrics.max_attitude));
      continue;
    }
    EXPECT_EQ(a.runs[i].metrics.rms_position, b.runs[i].metrics.rms_position);
    EXPECT_EQ(a.runs[i].metrics.max_attitude, b.runs[i].metrics.max_attitude);
    // The elastic plant's figures are in the file and read back as they were computed.
    ASSERT_TRUE(a.runs[i].rig.present);
    EXPECT_EQ(a.runs[i].rig.min_tension, r1.summaries[i].rig.min_tension);
    EXPECT_EQ(a.runs[i].rig.slack_events, r1.summaries[i].rig.slack_events);
    EXPECT_EQ(a.runs[i].rig.arrivals, r1.summaries[i].rig.arrivals);
    EXPECT_EQ(a.runs[i].rig.clipped_time, r1.summaries[i].rig.clipped_time);
    EXPECT_EQ(a.runs[i].rig.min_tension, b.runs[i].rig.min_tension);
  }
  // The statistics from the files equal those from the runs in memory.
  const auto from_runs = monte_carlo_statistics(s, r1.summaries);
  const auto from_file = monte_carlo_statistics(s, a.runs);
  for (std::size_t p = 0; p < 2; ++p)
    for (std::size_t l = 0; l < from_runs[p].limits.size(); ++l)
      EXPECT_EQ(from_runs[p].limits[l].broken, from_file[p].limits[l].broken)
          << from_runs[p].limits[l].name;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace wiresim
