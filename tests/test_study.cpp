// The study loader (study.hpp): the paper's study files parse to the paper's numbers, sweeps
// expand in the documented order, and every bad input gives a StudyError that names the file,
// the line, the key and what is wrong.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "wiresim/scenario.hpp"
#include "wiresim/study.hpp"
#include "scratch_dir.hpp"

namespace wiresim {
namespace {

namespace fs = std::filesystem;

const std::string kSource = WIRESIM_SOURCE_DIR;
constexpr const char* kEmbedded = "<embedded default>";

// Every bad-input study starts with these two lines, so its own lines start at line 3.
const std::string kHead = "[study]\nname = \"t\"\n";

// ----- helpers --------------------------------------------------------------------------------

/// The StudyError that loading `text` throws (a failed expectation if none is thrown).
StudyError error_of(const std::string& text, const std::string& path = "bad.toml") {
  try {
    load_study_text(text, path);
  } catch (const StudyError& e) {
    return e;
  }
  ADD_FAILURE() << "expected a StudyError for:\n" << text;
  return StudyError("", 0, 0, "", "no error");
}

/// Asserts the error's file, line, key, and that its message holds `part`.
void expect_error(const StudyError& e, int line, const std::string& key, const std::string& part,
                  const std::string& file = "bad.toml") {
  EXPECT_EQ(e.file(), file) << e.what();
  EXPECT_EQ(e.line(), line) << e.what();
  EXPECT_EQ(e.key(), key) << e.what();
  EXPECT_NE(std::string(e.what()).find(part), std::string::npos)
      << "message: " << e.what() << "\nexpected to contain: " << part;
  const std::string prefix = file + ":" + std::to_string(line) + ":";
  EXPECT_EQ(std::string(e.what()).rfind(prefix, 0), 0u) << e.what();
}

Scenario base_of(const std::string& body) { return load_study_text(kHead + body, "t.toml").base; }

/// A fresh directory for files written by one test.
fs::path scratch_dir() { return wiresim::testing::test_scratch_dir("wiresim_study"); }

void write_file(const fs::path& path, const std::string& text) {
  fs::create_directories(path.parent_path());
  std::ofstream(path) << text;
}

/// Every number of two scenarios, field by field. `ulps` allows the rail directions to differ
/// in the last digit (1/sqrt(2) spelled in a file vs computed).
void expect_same(const Scenario& a, const Scenario& b, bool direction_ulps = false) {
  for (int i = 0; i < 3; ++i) {
    SCOPED_TRACE("rail " + std::to_string(i + 1));
    const Rail& ra = a.geometry.rails[i];
    const Rail& rb = b.geometry.rails[i];
    EXPECT_EQ(ra.origin, rb.origin);
    for (int k = 0; k < 3; ++k) {
      if (direction_ulps)
        EXPECT_DOUBLE_EQ(ra.direction[k], rb.direction[k]);
      else
        EXPECT_EQ(ra.direction[k], rb.direction[k]);
    }
    EXPECT_EQ(ra.travel_min, rb.travel_min);
    EXPECT_EQ(ra.travel_max, rb.travel_max);
    EXPECT_EQ(a.geometry.attachments[i], b.geometry.attachments[i]);
  }
  EXPECT_EQ(a.body.mass, b.body.mass);
  EXPECT_EQ(a.body.inertia, b.body.inertia);
  EXPECT_EQ(a.reference.start, b.reference.start);
  EXPECT_EQ(a.reference.goal, b.reference.goal);
  EXPECT_EQ(a.reference.duration, b.reference.duration);
  EXPECT_EQ(a.loads.model, b.loads.model);
  EXPECT_EQ(a.loads.body_weight, b.loads.body_weight);
  EXPECT_EQ(a.loads.cadence, b.loads.cadence);
  EXPECT_EQ(a.loads.level, b.loads.level);
  EXPECT_EQ(a.loads.foot_lever, b.loads.foot_lever);
  EXPECT_EQ(a.loads.table_file, b.loads.table_file);
  const ControllerSpec& ca = a.controller;
  const ControllerSpec& cb = b.controller;
  EXPECT_EQ(ca.kind, cb.kind);
  EXPECT_EQ(ca.layout, cb.layout);
  EXPECT_EQ(ca.realisation, cb.realisation);
  EXPECT_EQ(ca.lambda, cb.lambda);
  EXPECT_EQ(ca.kd, cb.kd);
  EXPECT_EQ(ca.eta, cb.eta);
  EXPECT_EQ(ca.boundary_layer, cb.boundary_layer);
  EXPECT_EQ(ca.sample_rate, cb.sample_rate);
  for (const auto& [ga, gb] : {std::pair(ca.adaptation_rate, cb.adaptation_rate),
                               std::pair(ca.initial_estimate, cb.initial_estimate),
                               std::pair(ca.nominal, cb.nominal), std::pair(ca.bound, cb.bound)}) {
    EXPECT_EQ(ga.mass, gb.mass);
    EXPECT_EQ(ga.force, gb.force);
    EXPECT_EQ(ga.torque, gb.torque);
    EXPECT_EQ(ga.inertia, gb.inertia);
  }
  EXPECT_EQ(ca.robust_groups, cb.robust_groups);
  EXPECT_EQ(ca.bounds_source, cb.bounds_source);
  EXPECT_EQ(ca.gain_smoothing, cb.gain_smoothing);
  EXPECT_EQ(ca.projection, cb.projection);
  EXPECT_EQ(ca.projection_set, cb.projection_set);
  EXPECT_EQ(ca.sliding_stabilisation, cb.sliding_stabilisation);
  const SolverSpec& sa = a.solver;
  const SolverSpec& sb = b.solver;
  // The integrator each run uses (paper.toml says "bdf"; the embedded default "auto" resolves
  // to bdf for these continuous realisations).
  EXPECT_EQ(effective_method(a), effective_method(b));
  EXPECT_EQ(sa.rtol, sb.rtol);
  EXPECT_EQ(sa.atol, sb.atol);
  EXPECT_EQ(sa.horizon, sb.horizon);
  EXPECT_EQ(sa.max_steps, sb.max_steps);
  EXPECT_EQ(sa.max_step, sb.max_step);
  EXPECT_EQ(sa.max_events_at_instant, sb.max_events_at_instant);
  EXPECT_EQ(sa.sliding_tolerance, sb.sliding_tolerance);
  EXPECT_EQ(sa.sliding, sb.sliding);
  EXPECT_EQ(sa.chattering_window, sb.chattering_window);
  EXPECT_EQ(sa.chattering_events, sb.chattering_events);
  EXPECT_EQ(a.output.interval, b.output.interval);
  EXPECT_EQ(a.initial.pose_offset, b.initial.pose_offset);
  EXPECT_EQ(a.initial.twist, b.initial.twist);
  EXPECT_EQ(a.pitch_guard, b.pitch_guard);
}

// ----- the paper's studies --------------------------------------------------------------------

TEST(StudyPaper, DefaultStudyIsExactlyThePaperScenarioWithBothControllers) {
  const Study study = load_study_text(default_study_text(), kEmbedded);
  EXPECT_EQ(study.name, "paper");
  EXPECT_EQ(study.base.name, "paper");
  expect_same(study.base, paper_scenario());
  ASSERT_EQ(study.swept_keys, std::vector<std::string>{"controller.kind"});
  ASSERT_EQ(study.runs.size(), 2u);
  for (int r = 0; r < 2; ++r) {
    Scenario expected = paper_scenario();
    expected.controller.kind = r == 0 ? ControllerKind::adaptive : ControllerKind::robust;
    expect_same(study.runs[r].scenario, expected);
  }
  EXPECT_EQ(study.runs[0].id, "run-00000");
  EXPECT_EQ(study.runs[1].id, "run-00001");
  EXPECT_EQ(study.runs[1].index, 1);
  EXPECT_EQ(study.runs[1].scenario.name, "paper/run-00001");
  EXPECT_EQ(study.runs[1].scenario.controller.realisation, SwitchRealisation::filippov);
  using Swept = std::vector<std::pair<std::string, std::string>>;
  EXPECT_EQ(study.runs[0].swept, (Swept{{"controller.kind", "adaptive"}}));
  EXPECT_EQ(study.runs[1].swept, (Swept{{"controller.kind", "robust"}}));
}

TEST(StudyPaper, PaperTomlHasThePaperNumbersAndTheSameRunsAsTheDefault) {
  const std::string path = kSource + "/studies/paper.toml";
  const Study study = load_study(path);
  const Study embedded = load_study_text(default_study_text(), kEmbedded);
  EXPECT_EQ(study.path, path);
  EXPECT_EQ(study.name, "paper");
  // paper_geometry() computes 1/std::sqrt(2.0), one ulp below the correctly rounded
  // 0.7071067811865476 of data/paper_rails.toml.
  expect_same(study.base, paper_scenario(), true);
  EXPECT_NEAR(study.base.geometry.rails[2].direction[0], 1.0 / std::sqrt(2.0), 2e-16);
  EXPECT_EQ(study.swept_keys, embedded.swept_keys);
  ASSERT_EQ(study.runs.size(), embedded.runs.size());
  for (std::size_t r = 0; r < study.runs.size(); ++r) {
    EXPECT_EQ(study.runs[r].id, embedded.runs[r].id);
    EXPECT_EQ(study.runs[r].swept, embedded.runs[r].swept);
    EXPECT_EQ(study.runs[r].scenario.name, embedded.runs[r].scenario.name);
    expect_same(study.runs[r].scenario, embedded.runs[r].scenario, true);
  }
  // The text is kept verbatim for provenance.
  std::ifstream in(path);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(study.text, text);
}

TEST(StudyPaper, RailFileHoldsTheLayoutOfModelSection9) {
  const Geometry g = load_study(kSource + "/studies/paper.toml").base.geometry;
  const Geometry p = paper_geometry();
  EXPECT_EQ(g.rails[0].origin, Vec3(0.0, 0.0, -1.5));
  EXPECT_EQ(g.rails[1].origin, Vec3(-0.5, 0.0, -1.5));
  EXPECT_EQ(g.rails[2].origin, Vec3(0.0, 7.0, -1.5));
  EXPECT_EQ(g.rails[1].direction, Vec3(0.0, 1.0, 0.0));
  EXPECT_EQ(g.rails[2].direction, Vec3(0.7071067811865476, 0.7071067811865476, 0.0));
  EXPECT_NEAR(g.rails[2].direction.norm(), 1.0, 1e-15);
  EXPECT_EQ(g.attachments[2], Vec3(0.0, -1.0, 0.3));
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(g.rails[i].travel_min, -3.0);
    EXPECT_EQ(g.rails[i].travel_max, 10.0);
    EXPECT_EQ(g.attachments[i], p.attachments[i]);
    EXPECT_TRUE(g.rails[i].direction.isApprox(p.rails[i].direction, 1e-15));
  }
}

TEST(StudyPaper, AdaptiveAndRobustStudiesAreSingleRunsOfEachController) {
  const Study adaptive = load_study(kSource + "/studies/paper_adaptive.toml");
  ASSERT_EQ(adaptive.runs.size(), 1u);
  EXPECT_TRUE(adaptive.swept_keys.empty());
  EXPECT_EQ(adaptive.runs[0].id, "run-00000");
  EXPECT_TRUE(adaptive.runs[0].swept.empty());
  EXPECT_EQ(adaptive.runs[0].scenario.name, "paper_adaptive");
  expect_same(adaptive.runs[0].scenario, paper_scenario(), true);

  const Study robust = load_study(kSource + "/studies/paper_robust.toml");
  ASSERT_EQ(robust.runs.size(), 1u);
  const Scenario& s = robust.runs[0].scenario;
  EXPECT_EQ(s.name, "paper_robust");
  EXPECT_EQ(s.controller.kind, ControllerKind::robust);
  EXPECT_EQ(s.controller.realisation, SwitchRealisation::filippov);
  EXPECT_EQ(s.controller.bounds_source, RobustBoundsSource::explicit_);
  // MODEL.md §9: p_bar_R = (8, 25, 8, 0, 8, 1050, 25, 0, 0), P = (3, 225, 3, 25, 3, 350, 225, 25,
  // 25).
  EXPECT_EQ(s.controller.nominal.mass, 8.0);
  EXPECT_EQ(s.controller.nominal.force, Vec3(25.0, 0.0, 1050.0));
  EXPECT_EQ(s.controller.nominal.torque, Vec3(25.0, 0.0, 0.0));
  EXPECT_EQ(s.controller.bound.mass, 3.0);
  EXPECT_EQ(s.controller.bound.force, Vec3(225.0, 25.0, 350.0));
  EXPECT_EQ(s.controller.bound.torque, Vec3(225.0, 25.0, 25.0));
  EXPECT_EQ(s.controller.robust_groups, (std::array<bool, 4>{true, true, true, false}));
  Scenario expected = paper_scenario();
  expected.controller.kind = ControllerKind::robust;
  expect_same(s, expected, true);
}

// ----- values and their forms -----------------------------------------------------------------

TEST(StudyValues, AbsentTablesKeepThePaperDefaults) {
  const Scenario s = base_of("");
  expect_same(s, paper_scenario());
  EXPECT_EQ(s.name, "t");
}

TEST(StudyValues, IntegerLiteralsAreAcceptedWhereFloatsAreExpected) {
  const Scenario s = base_of(
      "[body]\nmass = 12\n[reference]\nstart = [0, 1, 1, 0, 0, 0]\n"
      "goal = [5, 6, 1, 0, 0, 1]\n");
  EXPECT_EQ(s.body.mass, 12.0);
  EXPECT_EQ(s.reference.goal, (Vec6() << 5, 6, 1, 0, 0, 1).finished());
  EXPECT_EQ(s.reference.duration, 8.0);  // not given: the default
}

TEST(StudyValues, GainsTakeAScalarASixVectorOrPositionAndAttitude) {
  const Scenario s = base_of(
      "[controller]\nlambda = 7\nkd = [1, 2, 3, 4, 5, 6]\neta = { position = 9.0 }\n"
      "boundary_layer = { position = 0.02, attitude = 0.03 }\n");
  EXPECT_EQ(s.controller.lambda, Vec6::Constant(7.0));
  EXPECT_EQ(s.controller.kd, (Vec6() << 1, 2, 3, 4, 5, 6).finished());
  EXPECT_EQ(s.controller.eta, (Vec6() << 9, 9, 9, 1, 1, 1).finished());  // attitude kept
  EXPECT_EQ(s.controller.boundary_layer, (Vec6() << 0.02, 0.02, 0.02, 0.03, 0.03, 0.03).finished());
}

TEST(StudyValues, InertiaTakesADiagonalOrASymmetricMatrix) {
  const Scenario s = base_of("[body]\ninertia = [[0.3, 0.01, 0], [0.01, 0.3, 0], [0, 0, 0.5]]\n");
  Mat3 j;
  j << 0.3, 0.01, 0, 0.01, 0.3, 0, 0, 0, 0.5;
  EXPECT_EQ(s.body.inertia, j);
}

TEST(StudyValues, ControllerGroupsProjectionAndSolverKeys) {
  const Scenario s = base_of(
      "[controller]\nkind = \"robust\"\nlayout = \"minimal13\"\nsgn = \"sampled\"\n"
      "projection = false\nrobust_groups = [\"mass\", \"inertia\"]\n"
      "[controller.adaptation_rate]\nforce = [1, 2, 3]\ntorque = 4\n"
      "[controller.initial_estimate]\ninertia_fraction = 0.8\n"
      "[controller.robust_bounds]\nsource = \"envelope\"\nbound = { mass = 2.5 }\n"
      "[solver]\nmethod = \"adams\"\nmax_steps = 1000\nsliding = false\n"
      "[output]\ninterval = 0.002\n[initial]\ntwist = [0.1, 0, 0, 0, 0, 0]\n");
  EXPECT_EQ(s.controller.kind, ControllerKind::robust);
  EXPECT_EQ(s.controller.layout, ParameterLayout::minimal13);
  EXPECT_EQ(s.controller.realisation, SwitchRealisation::sampled);
  EXPECT_FALSE(s.controller.projection);
  EXPECT_TRUE(s.controller.projection_set);
  EXPECT_EQ(s.controller.robust_groups, (std::array<bool, 4>{true, false, false, true}));
  EXPECT_EQ(s.controller.adaptation_rate.force, Vec3(1, 2, 3));
  EXPECT_EQ(s.controller.adaptation_rate.torque, Vec3::Constant(4.0));
  EXPECT_EQ(s.controller.adaptation_rate.mass, 1e3);
  EXPECT_EQ(s.controller.initial_estimate.inertia, 0.8);
  EXPECT_EQ(s.controller.bounds_source, RobustBoundsSource::envelope);
  EXPECT_EQ(s.controller.bound.mass, 2.5);
  EXPECT_EQ(s.solver.method, IntegratorMethod::adams);
  EXPECT_EQ(s.solver.max_steps, 1000);
  EXPECT_FALSE(s.solver.sliding);
  EXPECT_EQ(s.output.interval, 0.002);
  EXPECT_EQ(s.initial.twist[0], 0.1);
}

TEST(StudyValues, InlineRailsAreRead) {
  const std::string rails =
      "[[geometry.rail]]\norigin = [0, 0, -2]\ndirection = [0, 1, 0]\ntravel = [-1, 1]\n"
      "attachment = [1, 0, 0]\n";
  const Scenario s = base_of(rails + rails + rails);
  EXPECT_EQ(s.geometry.rails[2].origin, Vec3(0, 0, -2));
  EXPECT_EQ(s.geometry.rails[2].direction, Vec3(0, 1, 0));
  EXPECT_EQ(s.geometry.rails[2].travel_min, -1.0);
  EXPECT_EQ(s.geometry.attachments[1], Vec3(1, 0, 0));
}

TEST(StudyValues, KeyLinesRecordEveryKeyAndFallBackToTheEnclosingTable) {
  const Study study = load_study_text(kHead +
                                          "[body]\n"       // 3
                                          "mass = 11.0\n"  // 4
                                          "[geometry]\n"   // 5
                                          "file = \"" +
                                          kSource +
                                          "/data/paper_rails.toml\"\n"
                                          "[[sweep]]\n"  // 7
                                          "key = \"loads.body_weight\"\n"
                                          "values = [500.0]\n",
                                      "t.toml");
  EXPECT_EQ(study.line_of("study.name"), 2);
  EXPECT_EQ(study.line_of("body"), 3);
  EXPECT_EQ(study.line_of("body.mass"), 4);
  EXPECT_EQ(study.line_of("body.inertia"), 3);  // not set: its table
  EXPECT_EQ(study.line_of("geometry"), 5);
  EXPECT_EQ(study.line_of("geometry.file"), 6);
  EXPECT_EQ(study.line_of("solver.rtol"), 0);        // neither it nor its table was set
  EXPECT_EQ(study.line_of("loads.body_weight"), 7);  // set by the sweep
  EXPECT_EQ(study.key_lines.at("sweep"), 7);
  EXPECT_EQ(study.runs[0].scenario.loads.body_weight, 500.0);
}

// ----- sweeps ---------------------------------------------------------------------------------

TEST(StudySweep, AxesCombineAsACartesianProductWithTheFirstAxisSlowest) {
  const Study study = load_study_text(kHead +
                                          "[[sweep]]\nkey = \"loads.body_weight\"\n"
                                          "values = [400.0, 800.0, 1200.0]\n"
                                          "[[sweep]]\nkey = \"controller.kind\"\n"
                                          "values = [\"adaptive\", \"robust\"]\n",
                                      "t.toml");
  EXPECT_EQ(study.swept_keys, (std::vector<std::string>{"loads.body_weight", "controller.kind"}));
  ASSERT_EQ(study.runs.size(), 6u);
  const double weights[] = {400.0, 800.0, 1200.0};
  for (int r = 0; r < 6; ++r) {
    const RunSpec& run = study.runs[r];
    EXPECT_EQ(run.index, r);
    EXPECT_EQ(run.scenario.loads.body_weight, weights[r / 2]);
    EXPECT_EQ(run.scenario.controller.kind,
              r % 2 == 0 ? ControllerKind::adaptive : ControllerKind::robust);
    EXPECT_EQ(run.scenario.name, "t/" + run.id);
  }
  EXPECT_EQ(study.runs[5].id, "run-00005");
  using Swept = std::vector<std::pair<std::string, std::string>>;
  EXPECT_EQ(study.runs[3].swept,
            (Swept{{"loads.body_weight", "800.0"}, {"controller.kind", "robust"}}));
  EXPECT_EQ(study.base.loads.body_weight, 1000.0);  // the base is not swept
}

TEST(StudySweep, WorkedExampleOfTheDocsGivesTheDocumentedRuns) {
  // docs/study-format.md, "Worked example".
  const Study study = load_study_text(
      "[study]\nname = \"weights\"\n"
      "[[sweep]]\nkey = \"loads.body_weight\"\nrange = [400.0, 1200.0, 3]\n"
      "[[sweep]]\nkeys = [\"controller.kind\", \"controller.sgn\"]\n"
      "values = [[\"adaptive\", \"filippov\"], [\"robust\", \"boundary_layer\"]]\n",
      "weights.toml");
  EXPECT_EQ(study.swept_keys,
            (std::vector<std::string>{"loads.body_weight", "controller.kind", "controller.sgn"}));
  ASSERT_EQ(study.runs.size(), 6u);
  using Swept = std::vector<std::pair<std::string, std::string>>;
  EXPECT_EQ(study.runs[3].swept, (Swept{{"loads.body_weight", "800.0"},
                                        {"controller.kind", "robust"},
                                        {"controller.sgn", "boundary_layer"}}));
  EXPECT_EQ(study.runs[4].scenario.loads.body_weight, 1200.0);
  EXPECT_EQ(study.runs[4].scenario.controller.realisation, SwitchRealisation::filippov);
  EXPECT_EQ(study.runs[5].scenario.name, "weights/run-00005");
}

TEST(StudySweep, ZippedKeysVaryTogether) {
  const Study study = load_study_text(
      kHead +
          "[[sweep]]\nkeys = [\"controller.kind\", \"controller.sgn\"]\n"
          "values = [[\"adaptive\", \"filippov\"], [\"robust\", \"boundary_layer\"]]\n",
      "t.toml");
  EXPECT_EQ(study.swept_keys, (std::vector<std::string>{"controller.kind", "controller.sgn"}));
  ASSERT_EQ(study.runs.size(), 2u);
  EXPECT_EQ(study.runs[0].scenario.controller.kind, ControllerKind::adaptive);
  EXPECT_EQ(study.runs[0].scenario.controller.realisation, SwitchRealisation::filippov);
  EXPECT_EQ(study.runs[1].scenario.controller.kind, ControllerKind::robust);
  EXPECT_EQ(study.runs[1].scenario.controller.realisation, SwitchRealisation::boundary_layer);
  using Swept = std::vector<std::pair<std::string, std::string>>;
  EXPECT_EQ(study.runs[1].swept,
            (Swept{{"controller.kind", "robust"}, {"controller.sgn", "boundary_layer"}}));
}

TEST(StudySweep, RangeIncludesBothEndsAndCountOneGivesTheStart) {
  const Study study =
      load_study_text(kHead +
                          "[[sweep]]\nkey = \"loads.body_weight\"\n"
                          "range = [400.0, 1200.0, 5]\n"
                          "[[sweep]]\nkey = \"body.mass\"\nrange = [7.5, 99.0, 1]\n",
                      "t.toml");
  ASSERT_EQ(study.runs.size(), 5u);
  const double expected[] = {400.0, 600.0, 800.0, 1000.0, 1200.0};
  for (int r = 0; r < 5; ++r) {
    EXPECT_EQ(study.runs[r].scenario.loads.body_weight, expected[r]);
    EXPECT_EQ(study.runs[r].scenario.body.mass, 7.5);
  }
  EXPECT_EQ(study.runs[4].swept[0].second, "1200.0");
}

TEST(StudySweep, IntegerRangeSweepsAnIntegerKey) {
  const Study study = load_study_text(
      kHead + "[[sweep]]\nkey = \"solver.max_steps\"\nrange = [1000, 3000, 3]\n", "t.toml");
  ASSERT_EQ(study.runs.size(), 3u);
  EXPECT_EQ(study.runs[0].scenario.solver.max_steps, 1000);
  EXPECT_EQ(study.runs[2].scenario.solver.max_steps, 3000);
  EXPECT_EQ(study.runs[1].swept[0].second, "2000");
}

TEST(StudySweep, SweepCreatesTablesAndSetsPartsOfGains) {
  const Study study = load_study_text(
      kHead +
          "[[sweep]]\nkey = \"controller.kd.position\"\nvalues = [100.0, 200.0]\n"
          "[[sweep]]\nkey = \"initial.pose_offset\"\nvalues = [[0.01, 0, 0, 0, 0, 0]]\n",
      "t.toml");
  ASSERT_EQ(study.runs.size(), 2u);
  EXPECT_EQ(study.runs[1].scenario.controller.kd, (Vec6() << 200, 200, 200, 50, 50, 50).finished());
  EXPECT_EQ(study.runs[1].scenario.initial.pose_offset[0], 0.01);
  EXPECT_EQ(study.runs[1].swept[1].second, "[0.01, 0, 0, 0, 0, 0]");
}

TEST(StudySweep, SweptValueIsValidatedLikeABaseValueAtTheSweepLine) {
  const StudyError e = error_of(kHead +
                                "[[sweep]]\n"                    // 3
                                "key = \"loads.body_weight\"\n"  // 4
                                "values = [400.0,\n"             // 5
                                "          -5.0]\n");            // 6
  expect_error(e, 6, "loads.body_weight", "must be > 0, found -5");
  EXPECT_NE(std::string(e.what()).find("swept by sweep[0]: value 2 of 2, run-00001"),
            std::string::npos)
      << e.what();
}

TEST(StudySweep, SweptValueOfTheWrongTypeNamesTheKey) {
  const StudyError e = error_of(kHead + "[[sweep]]\nkey = \"controller.kind\"\nvalues = [3]\n");
  expect_error(e, 5, "controller.kind", "expected a string, found an integer");
}

TEST(StudySweep, EveryRunIsCheckedBeforeAnyIsReturned) {
  // The second axis' last value makes the horizon too short only for the last run.
  const StudyError e = error_of(kHead +
                                "[[sweep]]\nkey = \"body.mass\"\nvalues = [5.0, 6.0]\n"
                                "[[sweep]]\nkey = \"reference.duration\"\nvalues = [8.0, 12.0]\n");
  expect_error(e, 8, "reference.duration", "must be >= reference.duration (12 s)");
  EXPECT_NE(std::string(e.what()).find("run-00001"), std::string::npos) << e.what();
}

// ----- errors: TOML, keys, types --------------------------------------------------------------

TEST(StudyErrors, MalformedTomlGivesTheParserPositionAndDescription) {
  const StudyError e = error_of(kHead + "[body]\nmass = 10.0 kg\n");
  EXPECT_EQ(e.file(), "bad.toml");
  EXPECT_EQ(e.line(), 4);
  EXPECT_GT(e.column(), 0);
  EXPECT_EQ(e.key(), "");
  EXPECT_EQ(std::string(e.what()).rfind("bad.toml:4:", 0), 0u) << e.what();
}

TEST(StudyErrors, UnknownTableIsNamedByItsFirstKeyWithTheNearestValidKey) {
  const StudyError e = error_of(kHead + "[controler]\nkd = 1.0\n");
  expect_error(e, 3, "controler.kd", "unknown key 'controler.kd'; did you mean 'controller.kd'?");
}

TEST(StudyErrors, UnknownKeyInsideATableSuggestsTheNearestKeyAtThatLevel) {
  const StudyError e = error_of(kHead + "[body]\nmass = 10.0\nmas = 3.0\n");
  expect_error(e, 5, "body.mas", "unknown key 'body.mas'; did you mean 'body.mass'?");
  EXPECT_EQ(e.column(), 1);
}

TEST(StudyErrors, UnknownKeyInAnInlineTable) {
  const StudyError e = error_of(kHead + "[controller]\nkd = { positon = 1.0 }\n");
  expect_error(e, 4, "controller.kd.positon", "did you mean 'controller.kd.position'?");
}

TEST(StudyErrors, UnknownKeyInARailTable) {
  const StudyError e = error_of(kHead +
                                "[[geometry.rail]]\norigin = [0, 0, 0]\n"
                                "[[geometry.rail]]\norign = [0, 0, 0]\n");
  expect_error(e, 6, "geometry.rail[1].orign", "did you mean 'geometry.rail[1].origin'?");
}

TEST(StudyErrors, UnknownKeyInASweepEntry) {
  const StudyError e = error_of(kHead + "[[sweep]]\nkye = \"body.mass\"\nvalues = [1.0]\n");
  expect_error(e, 4, "sweep[0].kye", "did you mean 'sweep[0].key'?");
}

TEST(StudyErrors, UnknownTopLevelKeySuggestsAFullDottedName) {
  const StudyError e = error_of("solvr.rtol = 1e-7\n" + kHead);
  expect_error(e, 1, "solvr.rtol", "did you mean 'solver.rtol'?");
}

TEST(StudyErrors, KeyInTheWrongTableSuggestsWhereItBelongs) {
  expect_error(error_of(kHead + "[body]\nduration = 8.0\n"), 4, "body.duration",
               "did you mean 'reference.duration'?");
  expect_error(error_of(kHead + "[solver]\ninterval = 0.01\n"), 4, "solver.interval",
               "did you mean 'output.interval'?");
  expect_error(error_of(kHead + "[controller]\nlamda = 2.0\n"), 4, "controller.lamda",
               "did you mean 'controller.lambda'?");
}

TEST(StudyErrors, KeyInATableThatDoesNotExistNamesTheTableItBelongsTo) {
  // Issue 10: '[gait] level' suggested 'geometry.rail'; 'level' is a key of [loads].
  expect_error(error_of(kHead + "[gait]\nlevel = 1.0\n"), 3, "gait.level",
               "unknown key 'gait.level'; did you mean 'loads.level'? ('level' is a key of "
               "[loads])");
  // A name found in several tables lists them all.
  const StudyError e = error_of(kHead + "[gait]\nmass = 1.0\n");
  EXPECT_NE(std::string(e.what()).find("did you mean 'body.mass'?"), std::string::npos) << e.what();
  EXPECT_NE(std::string(e.what()).find("[body], [controller.adaptation_rate]"), std::string::npos)
      << e.what();
  // A typo of a key in its own table is not sent elsewhere.
  expect_error(error_of(kHead + "[loads]\nlevl = 1.0\n"), 4, "loads.levl",
               "did you mean 'loads.level'?");
}

TEST(StudyErrors, WrongTypeSaysWhatWasExpectedAndFound) {
  expect_error(error_of(kHead + "[body]\nmass = \"ten\"\n"), 4, "body.mass",
               "expected a number, found a string");
  expect_error(error_of(kHead + "[solver]\nsliding = 1\n"), 4, "solver.sliding",
               "expected a boolean (true or false), found an integer");
  expect_error(error_of(kHead + "[solver]\nmax_steps = 1.5e5\n"), 4, "solver.max_steps",
               "expected an integer, found a floating-point number");
  expect_error(error_of("body = 3\n" + kHead), 1, "body", "expected a table, found an integer");
}

TEST(StudyErrors, WrongArrayLength) {
  expect_error(
      error_of(kHead + "[reference]\nstart = [0, 1, 1, 0, 0]\ngoal = [0, 0, 0, 0, 0, 0]\n"), 4,
      "reference.start", "expected an array of 6 numbers, found 5 values");
  expect_error(error_of(kHead + "[loads]\nfoot_lever = [0.0, 0.3]\n"), 4, "loads.foot_lever",
               "expected an array of 3 numbers, found 2 values");
}

TEST(StudyErrors, ArrayElementOfTheWrongTypeIsLocatedAtTheElement) {
  const StudyError e = error_of(kHead + "[initial]\ntwist = [0, \"x\", 0, 0, 0, 0]\n");
  expect_error(e, 4, "initial.twist", "element 2 of 6: expected a number, found a string");
  EXPECT_EQ(e.column(), 13);
}

TEST(StudyErrors, MissingStudyNameIsReportedAtTheEnclosingTable) {
  expect_error(error_of("[body]\nmass = 10.0\n"), 1, "study.name",
               "missing required key 'study.name'");
  expect_error(error_of("\n[study]\ndescription = \"x\"\n"), 2, "study.name",
               "missing required key 'study.name'");
}

TEST(StudyErrors, GivenReferenceNeedsStartAndGoal) {
  expect_error(error_of(kHead + "\n[reference]\nstart = [0, 0, 0, 0, 0, 0]\n"), 4, "reference.goal",
               "missing required key 'reference.goal'");
}

TEST(StudyErrors, EveryRailNeedsAllFourKeys) {
  const std::string rail =
      "[[geometry.rail]]\norigin = [0, 0, 0]\ndirection = [1, 0, 0]\ntravel = [0, 1]\n"
      "attachment = [0, 0, 0]\n";  // 5 lines
  const StudyError e = error_of(kHead + rail +
                                "[[geometry.rail]]\norigin = [0, 0, 0]\ndirection = [1, 0, 0]\n"
                                "attachment = [0, 0, 0]\n" +
                                rail);
  expect_error(e, 8, "geometry.rail[1].travel", "missing required key 'geometry.rail[1].travel'");
}

TEST(StudyErrors, UnknownEnumValueListsTheValidOnes) {
  expect_error(error_of(kHead + "[controller]\nkind = \"pid\"\n"), 4, "controller.kind",
               "unknown value 'pid'; expected one of: adaptive, robust");
  expect_error(error_of(kHead + "[loads]\nmodel = \"wind\"\n"), 4, "loads.model",
               "expected one of: paper, gait, passive, material, table");
  expect_error(error_of(kHead + "[controller]\nsgn = \"tanh\"\n"), 4, "controller.sgn",
               "expected one of: filippov, boundary_layer, sampled");
  expect_error(error_of(kHead + "[controller]\nrobust_groups = [\"mass\", \"drag\"]\n"), 4,
               "controller.robust_groups", "element 2 of 2: unknown value 'drag'");
  expect_error(error_of(kHead + "[controller]\nrobust_groups = [\"mass\", \"mass\"]\n"), 4,
               "controller.robust_groups", "'mass' is listed twice");
}

// ----- errors: ranges -------------------------------------------------------------------------

TEST(StudyErrors, NonPositiveMassIsRejected) {
  expect_error(error_of(kHead + "[body]\nmass = -1.0\n"), 4, "body.mass", "must be > 0, found -1");
  expect_error(error_of(kHead + "[body]\nmass = 0\n"), 4, "body.mass", "must be > 0, found 0");
}

TEST(StudyErrors, InertiaMustBeSymmetricPositiveDefinite) {
  expect_error(error_of(kHead + "[body]\ninertia = [0.2, -0.2, 0.4]\n"), 4, "body.inertia",
               "element 2 of 3: must be > 0, found -0.2");
  expect_error(error_of(kHead + "[body]\ninertia = [[1, 0.1, 0], [0.2, 1, 0], [0, 0, 1]]\n"), 4,
               "body.inertia", "not symmetric");
  expect_error(error_of(kHead + "[body]\ninertia = [[1, 2, 0], [2, 1, 0], [0, 0, 1]]\n"), 4,
               "body.inertia", "not positive definite (smallest eigenvalue -");
}

// body.inertia_xx ... _yz (issue 13): one entry of J0 each, after body.inertia; the final J0
// must be a rigid body's (positive definite, principal moments obeying the triangle inequality).
TEST(StudyErrors, InertiaMustObeyTheTriangleInequalityWhicheverKeysSetIt) {
  // The paper's flat plate, J_zz = J_xx + J_yy exactly, is admitted (equality).
  EXPECT_EQ(base_of("[body]\ninertia = [0.225, 0.225, 0.45]\n").body.inertia(2, 2), 0.45);
  expect_error(error_of(kHead + "[body]\ninertia = [0.1, 0.2, 0.5]\n"), 4, "body.inertia",
               "breaks the triangle inequality of a rigid body's principal moments (J1 <= J2 + "
               "J3): principal moments 0.1, 0.2, 0.5 kg m^2, and 0.5 > 0.1 + 0.2");
  // An element key: blamed at its own line, and every key that set J0 is named.
  expect_error(error_of(kHead + "[body]\ninertia = [0.225, 0.225, 0.45]\ninertia_zz = 0.46\n"), 5,
               "body.inertia_zz",
               "and 0.46 > 0.225 + 0.225; J0 set by body.inertia, body.inertia_zz");
  expect_error(error_of(kHead + "[body]\ninertia_xx = 0.1\n"), 4, "body.inertia_xx",
               "principal moments 0.1, 0.225, 0.45 kg m^2, and 0.45 > 0.1 + 0.225; J0 set by "
               "body.inertia_xx");
  expect_error(error_of(kHead + "[body]\ninertia_yy = -0.1\n"), 4, "body.inertia_yy",
               "must be > 0, found -0.1");
  // A product of inertia too large for the diagonal: not positive definite.
  expect_error(error_of(kHead + "[body]\ninertia_xy = 0.3\n"), 4, "body.inertia_xy",
               "the inertia matrix is not positive definite (principal moments -0.07");
  expect_error(error_of(kHead + "[body]\ninertia_xz = \"big\"\n"), 4, "body.inertia_xz",
               "expected a number, found a string");
}

TEST(StudyValues, InertiaElementKeysSetOneEntryAfterTheMatrix) {
  const Scenario s = base_of(
      "[body]\ninertia = [0.3, 0.3, 0.5]\ninertia_yy = 0.35\ninertia_xz = 0.02\n"
      "inertia_yz = -0.01\n");
  Mat3 j;
  j << 0.3, 0.0, 0.02, 0.0, 0.35, -0.01, 0.02, -0.01, 0.5;
  EXPECT_EQ(s.body.inertia, j);  // symmetric: both entries of each product
  const Scenario d = base_of("[body]\ninertia_xx = 0.25\n");  // over the default J0
  EXPECT_EQ(d.body.inertia, Vec3(0.25, 0.225, 0.45).asDiagonal().toDenseMatrix());
}

TEST(StudyErrors, RailDirectionMustBeAUnitVector) {
  const std::string rest = "travel = [0, 1]\nattachment = [0, 0, 0]\norigin = [0, 0, 0]\n";
  const std::string good = "[[geometry.rail]]\ndirection = [0, 1, 0]\n" + rest;  // 5 lines
  expect_error(
      error_of(kHead + "[[geometry.rail]]\ndirection = [0.5, 0, 0]\n" + rest + good + good), 4,
      "geometry.rail[0].direction",
      "not a unit vector (|s| = 0.5, more than 1e-05 from 1); normalised it is [1, 0, 0]");
  expect_error(error_of(kHead + good + "[[geometry.rail]]\ndirection = [0, 0, 0]\n" + rest + good),
               9, "geometry.rail[1].direction",
               "not a unit vector (|s| = 0, more than 1e-05 from 1)");
}

TEST(StudyErrors, RailCountTravelAndSource) {
  const std::string rail =
      "[[geometry.rail]]\norigin = [0, 0, 0]\ndirection = [1, 0, 0]\ntravel = [2, 1]\n"
      "attachment = [0, 0, 0]\n";
  expect_error(error_of(kHead + rail + rail), 3, "geometry.rail",
               "expected exactly 3 rails, found 2");
  expect_error(error_of(kHead + rail + rail + rail), 6, "geometry.rail[0].travel",
               "expected [min, max] with min < max, found [2, 1]");
  expect_error(error_of(kHead + "[geometry]\nfile = \"x.toml\"\n" + rail), 4, "geometry.file",
               "not both");
  expect_error(error_of(kHead + "[geometry]\n"), 3, "geometry", "needs either file");
}

TEST(StudyErrors, ReferenceSolverAndOutputRanges) {
  expect_error(error_of(kHead + "[reference]\nstart = [0, 0, 0, 0, 0, 0]\n"
                                "goal = [0, 0, 0, 0, 0, 0]\nduration = 0.0\n"),
               6, "reference.duration", "must be > 0, found 0");
  expect_error(error_of(kHead + "[solver]\nrtol = 0.1\n"), 4, "solver.rtol",
               "must be in (0, 0.01], found 0.1");
  expect_error(error_of(kHead + "[solver]\natol = 0\n"), 4, "solver.atol", "must be > 0");
  expect_error(error_of(kHead + "[solver]\nmax_steps = 0\n"), 4, "solver.max_steps",
               "must be >= 1, found 0");
  expect_error(error_of(kHead + "[solver]\nhorizon = 5.0\n"), 4, "solver.horizon",
               "the horizon (5 s) must be >= reference.duration (8 s)");
  expect_error(error_of(kHead + "[reference]\nstart = [0, 0, 0, 0, 0, 0]\n"
                                "goal = [0, 0, 0, 0, 0, 0]\nduration = 12.0\n"),
               6, "reference.duration", "set solver.horizon");
  expect_error(error_of(kHead + "[output]\ninterval = 0.0015\n"), 4, "output.interval",
               "must be a positive integer multiple of 0.001 s");
  expect_error(error_of(kHead + "[output]\ninterval = 0.0001\n"), 4, "output.interval",
               "multiple of 0.001 s");
}

TEST(StudyErrors, LoadAndControllerRanges) {
  expect_error(error_of(kHead + "[loads]\nbody_weight = 0.0\n"), 4, "loads.body_weight",
               "must be > 0");
  expect_error(error_of(kHead + "[loads]\ncadence = 6.0\n"), 4, "loads.cadence",
               "must be in (0, 5], found 6");
  expect_error(error_of(kHead + "[loads]\nlevel = 1.5\n"), 4, "loads.level",
               "must be in [0, 1], found 1.5");
  expect_error(error_of(kHead + "[controller]\nboundary_layer = 0\n"), 4,
               "controller.boundary_layer", "must be > 0, found 0");
  expect_error(error_of(kHead + "[controller]\nlambda = { attitude = -1 }\n"), 4,
               "controller.lambda.attitude", "must be > 0, found -1");
  expect_error(error_of(kHead + "[controller]\nsample_rate = -1000\n"), 4, "controller.sample_rate",
               "must be > 0");
  expect_error(error_of(kHead + "[controller]\ngain_smoothing = -1e-3\n"), 4,
               "controller.gain_smoothing", "must be >= 0");
  expect_error(error_of(kHead + "[controller.adaptation_rate]\nforce = [1, 0, 1]\n"), 4,
               "controller.adaptation_rate.force", "element 2 of 3: must be > 0, found 0");
  expect_error(error_of(kHead + "[controller.initial_estimate]\ninertia_fraction = 0\n"), 4,
               "controller.initial_estimate.inertia_fraction", "must be > 0");
  expect_error(error_of(kHead + "[controller.robust_bounds]\nbound = { mass = -3.0 }\n"), 4,
               "controller.robust_bounds.bound.mass", "must be >= 0, found -3");
}

TEST(StudyErrors, PitchGuardNamesTheKeyNearTheRollPitchYawSingularity) {
  const std::string start = "start = [0, 0, 0, 0, 0, 0]\n";
  const StudyError goal =
      error_of(kHead + "[reference]\n" + start + "goal = [0, 0, 0, 0, 1.4, 0]\n");
  expect_error(goal, 5, "reference.goal",
               "pitch 1.4 rad (80.2 deg) is at or beyond the pitch guard");
  // start + offset = 1.2 rad (68.8 deg): inside the guard, so this study is valid.
  const Scenario ok = base_of(
      "[reference]\nstart = [0, 0, 0, 0, 1.3, 0]\n"
      "goal = [0, 0, 0, 0, 0, 0]\n"
      "[initial]\npose_offset = [0, 0, 0, 0, -0.1, 0]\n");
  EXPECT_EQ(ok.reference.start[4], 1.3);
}

TEST(StudyErrors, PitchGuardAppliesToThePerturbedStart) {
  const StudyError e = error_of(kHead +
                                "[reference]\nstart = [0, 0, 0, 0, 1.3, 0]\n"
                                "goal = [0, 0, 0, 0, 0, 0]\n"
                                "[initial]\npose_offset = [0, 0, 0, 0, 0.1, 0]\n");
  expect_error(e, 7, "initial.pose_offset", "the initial (start + pose_offset) pitch 1.4");
}

// ----- errors: sweeps -------------------------------------------------------------------------

TEST(StudySweepErrors, KeyThatIsNotASchemaKeyGetsASuggestion) {
  expect_error(error_of(kHead + "[[sweep]]\nkey = \"loads.bodyweight\"\nvalues = [1.0]\n"), 4,
               "sweep[0].key",
               "'loads.bodyweight' is not a study key; did you mean 'loads.body_weight'?");
}

TEST(StudySweepErrors, KeyThatCannotBeSwept) {
  expect_error(error_of(kHead + "[[sweep]]\nkey = \"study.name\"\nvalues = [\"a\"]\n"), 4,
               "sweep[0].key", "'study.name' cannot be swept");
  expect_error(
      error_of(kHead + "[[sweep]]\nkey = \"controller.adaptation_rate\"\nvalues = [1.0]\n"), 4,
      "sweep[0].key", "cannot be swept");
  expect_error(error_of(kHead + "[[sweep]]\nkeys = [\"body.mass\", \"geometry.rail.origin\"]\n"
                                "values = [[1.0, [0, 0, 0]]]\n"),
               4, "sweep[0].keys", "element 2 of 2: 'geometry.rail.origin' cannot be swept");
}

TEST(StudySweepErrors, EmptyValues) {
  expect_error(error_of(kHead + "[[sweep]]\nkey = \"body.mass\"\nvalues = []\n"), 5,
               "sweep[0].values", "is empty");
}

TEST(StudySweepErrors, ZippedTupleOfTheWrongLength) {
  const StudyError e = error_of(kHead +
                                "[[sweep]]\nkeys = [\"controller.kind\", \"controller.sgn\"]\n"
                                "values = [[\"adaptive\", \"filippov\"],\n"
                                "          [\"robust\"]]\n");
  expect_error(e, 6, "sweep[0].values", "element 2 of 2: the tuple has 1 value; expected 2");
}

TEST(StudySweepErrors, RangeCountBelowOne) {
  expect_error(error_of(kHead + "[[sweep]]\nkey = \"body.mass\"\nrange = [1.0, 2.0, 0]\n"), 5,
               "sweep[0].range", "the count must be >= 1, found 0");
  expect_error(error_of(kHead + "[[sweep]]\nkey = \"body.mass\"\nrange = [1.0, 2.0]\n"), 5,
               "sweep[0].range", "expected [start, stop, count], found 2 values");
}

TEST(StudySweepErrors, KeyAndKeysTogetherOrNeither) {
  expect_error(error_of(kHead + "[[sweep]]\nkey = \"body.mass\"\nkeys = [\"body.mass\"]\n"
                                "values = [1.0]\n"),
               5, "sweep[0].keys",
               "give either 'key' (one key) or 'keys' (a zipped axis), not both");
  expect_error(error_of(kHead + "[[sweep]]\nvalues = [1.0]\n"), 3, "sweep[0].key",
               "missing required key 'sweep[0].key' (or 'keys' for a zipped axis)");
}

TEST(StudySweepErrors, ValuesAndRangeTogetherOrNeither) {
  expect_error(error_of(kHead + "[[sweep]]\nkey = \"body.mass\"\nvalues = [1.0]\n"
                                "range = [1.0, 2.0, 3]\n"),
               6, "sweep[0].range", "give either 'values' or 'range', not both");
  expect_error(error_of(kHead + "\n[[sweep]]\nkey = \"body.mass\"\n"), 4, "sweep[0].values",
               "missing required key 'sweep[0].values'");
}

TEST(StudySweepErrors, KeySweptTwice) {
  expect_error(error_of(kHead + "[[sweep]]\nkey = \"controller.kd\"\nvalues = [1.0]\n"
                                "[[sweep]]\nkey = \"controller.kd.position\"\nvalues = [2.0]\n"),
               7, "sweep[1].key", "'controller.kd.position' is already swept by sweep[0]");
}

TEST(StudySweepErrors, SweepIntoAKeyThatIsNotATable) {
  const StudyError e = error_of(kHead +
                                "[controller]\nkd = 100.0\n"
                                "[[sweep]]\nkey = \"controller.kd.position\"\n"
                                "values = [2.0]\n");
  expect_error(e, 7, "controller.kd.position",
               "'controller.kd' is a floating-point number in the study, not a table");
}

// ----- files: study, includes, rail files, load tables ----------------------------------------

TEST(StudyFiles, ErrorInAFileOnDiskNamesTheFileAndLine) {
  const fs::path dir = scratch_dir();
  const fs::path path = dir / "study.toml";
  write_file(path, kHead + "[body]\nmass = 10.0\n\n[controller]\nkd = { position = -1.0 }\n");
  try {
    load_study(path.string());
    FAIL() << "expected a StudyError";
  } catch (const StudyError& e) {
    expect_error(e, 7, "controller.kd.position", "must be >= 0, found -1", path.string());
    EXPECT_EQ(std::string(e.what()),
              path.string() + ":7:8: key 'controller.kd.position': must be >= 0, found -1");
  }
}

TEST(StudyFiles, MissingStudyFileIsAnErrorAtLineZero) {
  const fs::path path = scratch_dir() / "nope.toml";
  try {
    load_study(path.string());
    FAIL() << "expected a StudyError";
  } catch (const StudyError& e) {
    EXPECT_EQ(e.file(), path.string());
    EXPECT_EQ(e.line(), 0);
    EXPECT_NE(std::string(e.what()).find("cannot read the study file"), std::string::npos);
  }
}

TEST(StudyFiles, IncludesMergeTablesRelativeToTheStudyFile) {
  const fs::path dir = scratch_dir();
  write_file(dir / "common" / "gains.toml",
             "[controller]\nkd = 1500.0\n[controller.adaptation_rate]\nmass = 2e3\n");
  write_file(dir / "study.toml",
             "include = [\"common/gains.toml\"]\n" + kHead + "[controller]\nkind = \"robust\"\n");
  const Study study = load_study((dir / "study.toml").string());
  EXPECT_EQ(study.base.controller.kind, ControllerKind::robust);
  EXPECT_EQ(study.base.controller.kd, Vec6::Constant(1500.0));
  EXPECT_EQ(study.base.controller.adaptation_rate.mass, 2e3);
  EXPECT_EQ(study.line_of("controller.kind"), 5);
  EXPECT_EQ(study.line_of("include"), 1);
}

TEST(StudyFiles, KeySetInTheStudyAndInAnIncludeNamesBothPlaces) {
  const fs::path dir = scratch_dir();
  write_file(dir / "gains.toml", "\n[controller]\nkd = 1500.0\n");
  write_file(dir / "study.toml",
             "include = [\"gains.toml\"]\n" + kHead + "[controller]\nkd = 2000.0\n");
  try {
    load_study((dir / "study.toml").string());
    FAIL() << "expected a StudyError";
  } catch (const StudyError& e) {
    expect_error(e, 5, "controller.kd",
                 "set both here and in " + (dir / "gains.toml").string() + ":3:1",
                 (dir / "study.toml").string());
  }
}

TEST(StudyFiles, MissingIncludeIsReportedAtTheIncludeKey) {
  const StudyError e = error_of("include = [\"no-such-file.toml\"]\n" + kHead);
  expect_error(e, 1, "include", "cannot read 'no-such-file.toml'");
}

TEST(StudyFiles, ErrorInARailFileNamesThatFileAndLine) {
  const fs::path dir = scratch_dir();
  write_file(dir / "rails.toml",
             "[[rail]]\norigin = [0, 0, 0]\ndirection = [1, 0, 0]\ntravel = [0, 1]\n"
             "attachment = [0, 0, 0]\n[[rail]]\norigin = [0, 0, 0]\ndirection = [1, 1, 0]\n"
             "travel = [0, 1]\nattachment = [0, 0, 0]\n[[rail]]\n");
  write_file(dir / "s" / "study.toml", kHead + "[geometry]\nfile = \"../rails.toml\"\n");
  try {
    load_study((dir / "s" / "study.toml").string());
    FAIL() << "expected a StudyError";
  } catch (const StudyError& e) {
    expect_error(
        e, 8, "rail[1].direction",
        "not a unit vector (|s| = 1.4142135623730951, more than 1e-05 from 1); normalised it "
        "is [0.707106781, 0.707106781, 0] (in the rail file named by geometry.file at " +
            (dir / "s" / "study.toml").string() + ":4:1)",
        (dir / "rails.toml").string());
  }
  const StudyError missing = error_of(kHead + "[geometry]\nfile = \"no-rails.toml\"\n");
  expect_error(missing, 4, "geometry.file", "cannot read the rail file 'no-rails.toml'");
}

TEST(StudyFiles, LoadTableIsReadRelativeToTheStudyFile) {
  const fs::path dir = scratch_dir();
  write_file(dir / "loads.csv", "t,fx,fy,fz,tx,ty,tz\n0,1,2,3,4,5,6\n1,1,2,4,4,5,6\n");
  write_file(dir / "study.toml", kHead + "[loads]\nmodel = \"table\"\ntable = \"loads.csv\"\n");
  const Study study = load_study((dir / "study.toml").string());
  ASSERT_EQ(study.base.loads.table.size(), 2u);
  EXPECT_EQ(study.base.loads.table[1].force, Vec3(1, 2, 4));
  EXPECT_EQ(study.base.loads.table_file, (dir / "loads.csv").string());
}

TEST(StudyFiles, BadLoadTableBecomesAStudyErrorAtLoadsTable) {
  const fs::path dir = scratch_dir();
  write_file(dir / "loads.csv", "t,fx,fy,fz,tx,ty,tz\n0,1,2,3,4,5,6\n0.5,1,2,x,4,5,6\n");
  write_file(dir / "study.toml", kHead + "[loads]\nmodel = \"table\"\ntable = \"loads.csv\"\n");
  try {
    load_study((dir / "study.toml").string());
    FAIL() << "expected a StudyError";
  } catch (const StudyError& e) {
    expect_error(e, 5, "loads.table",
                 (dir / "loads.csv").string() + ":3:", (dir / "study.toml").string());
  }
  expect_error(error_of(kHead + "[loads]\nmodel = \"table\"\n"), 3, "loads.table",
               "missing required key 'loads.table'");
}

}  // namespace
}  // namespace wiresim
