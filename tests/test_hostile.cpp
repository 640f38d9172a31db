// Issue 10, "Inputs that are wrong but parse" and the hostile inputs of "Known defects": angles
// in degrees, a body weight in kg, unit vectors, keys that cannot be swept, unbounded inputs
// (a load table that is a device or a FIFO, a key of a megabyte, a huge values list, a huge
// horizon), numbers that lie (NaN or inf in a run), output.interval and horizon ranges, the
// smaller defects (a tiny horizon, a /proc rail file, a file included twice), and rerunning one
// run of a results file. Each bad input is checked in the loader (file, line, key, message)
// and through the CLI (exit code, message on stderr).
#include <gtest/gtest.h>
#include <hdf5.h>
#include <sys/stat.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "cli_run.hpp"
#include "wiresim/results_file.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/simulation.hpp"
#include "wiresim/study.hpp"
#include "scratch_dir.hpp"

namespace wiresim {
namespace {

namespace fs = std::filesystem;
using testing::CliResult;
using testing::contains;
using testing::run_cli;

const std::string kHead = "[study]\nname = \"t\"\n";  // lines 1-2

fs::path scratch_dir() { return wiresim::testing::test_scratch_dir("wiresim_hostile"); }

fs::path write(const fs::path& p, const std::string& text) {
  std::ofstream(p, std::ios::binary) << text;
  return p;
}

StudyError error_of(const std::string& text, const std::string& path = "bad.toml") {
  try {
    load_study_text(text, path);
  } catch (const StudyError& e) {
    return e;
  }
  ADD_FAILURE() << "expected a StudyError for:\n" << text.substr(0, 400);
  return StudyError("", 0, 0, "", "no error");
}

// The error names `file` at `line`, the key, and holds `part`.
void expect_error(const StudyError& e, const std::string& file, int line, const std::string& key,
                  const std::string& part) {
  EXPECT_EQ(e.file(), file) << e.what();
  EXPECT_EQ(e.line(), line) << e.what();
  EXPECT_EQ(e.key(), key) << e.what();
  EXPECT_TRUE(contains(e.what(), part)) << e.what() << "\nexpected: " << part;
  EXPECT_EQ(std::string(e.what()).rfind(file + ":" + std::to_string(line) + ":", 0), 0u)
      << e.what();
}

// The CLI refuses the study file: exit 2, and stderr names FILE:LINE and the key, and `part`.
void expect_cli_refuses(const fs::path& study, int line, const std::string& key,
                        const std::string& part, const std::string& command = "check") {
  const CliResult r = run_cli({command, study.string()});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_TRUE(
      contains(r.err, "wiresim: error: " + study.string() + ":" + std::to_string(line) + ":"))
      << r.err;
  EXPECT_TRUE(contains(r.err, "key '" + key + "'")) << r.err;
  EXPECT_TRUE(contains(r.err, part)) << r.err;
  EXPECT_LT(r.seconds, 10.0) << r.err;
}

const std::string kReference =  // lines 3-6
    "[reference]\nstart = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]\n"
    "goal = [1.0, 1.5, 1.0, 0.0, 0.0, 0.0]\nduration = 2.0\n";

// ----- angles in degrees -----------------------------------------------------------------------

TEST(WrongButParses, RollBeyondPiIsRefusedAskingWhetherDegreesWereMeant) {
  const std::string goal =
      "[reference]\nstart = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]\n"
      "goal = [1.0, 1.5, 1.0, 45.0, 0.0, 0.0]\nduration = 2.0\n";
  expect_error(error_of(kHead + goal), "bad.toml", 5, "reference.goal",
               "the goal roll 45 rad is beyond +-pi (180 deg): angles are in radians; were "
               "degrees meant? (45 deg is 0.785398 rad)");
  const std::string start =
      "[reference]\nstart = [0.5, 1.0, 1.0, -3.2, 0.0, 0.0]\n"
      "goal = [1.0, 1.5, 1.0, 0.0, 0.0, 0.0]\nduration = 2.0\n";
  expect_error(error_of(kHead + start), "bad.toml", 4, "reference.start", "the start roll -3.2");
  // The initial pose is start + pose_offset: each within +-pi, their sum beyond it.
  const std::string initial =
      "[reference]\nstart = [0.5, 1.0, 1.0, 3.0, 0.0, 0.0]\n"
      "goal = [1.0, 1.5, 1.0, 0.0, 0.0, 0.0]\nduration = 2.0\n"
      "[initial]\npose_offset = [0, 0, 0, 0.5, 0, 0]\n";
  expect_error(error_of(kHead + initial), "bad.toml", 8, "initial.pose_offset",
               "the initial (start + pose_offset) roll 3.5 rad is beyond +-pi");
  // +-pi itself and a roll just inside are fine.
  EXPECT_NO_THROW(load_study_text(kHead + "[reference]\nstart = [0.5, 1, 1, 3.14159, 0, 0]\n"
                                          "goal = [1, 1.5, 1, -3.14159, 0, 0]\n",
                                  "ok.toml"));
  // A swept roll is checked like a base value, at the sweep.
  expect_error(error_of(kHead + kReference +
                        "[[sweep]]\nkey = \"reference.goal\"\n"
                        "values = [[1.0, 1.5, 1.0, 0.1, 0, 0], [1.0, 1.5, 1.0, 90.0, 0, 0]]\n"),
               "bad.toml", 9, "reference.goal", "run-00001");
  const fs::path dir = scratch_dir();
  expect_cli_refuses(write(dir / "roll.toml", kHead + goal), 5, "reference.goal",
                     "were degrees meant?", "run");
}

TEST(WrongButParses, YawBeyondPiIsOnlyAWarningWithItsPlace) {
  const std::string yaw =
      "[reference]\nstart = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]\n"
      "goal = [1.0, 1.5, 1.0, 0.0, 0.0, 4.0]\nduration = 2.0\n";
  const Study s = load_study_text(kHead + yaw, "y.toml");
  ASSERT_EQ(s.warnings.size(), 1u);
  EXPECT_EQ(s.warnings[0].rfind("y.toml:5:1: key 'reference.goal': the goal yaw 4 rad is beyond "
                                "+-pi (180 deg)",
                                0),
            0u)
      << s.warnings[0];
  EXPECT_TRUE(contains(s.warnings[0], "were degrees meant? (4 deg is 0.0698132 rad)"));
  EXPECT_EQ(s.base.reference.goal[5], 4.0);  // used as given
  EXPECT_TRUE(load_study_text(kHead + kReference, "ok.toml").warnings.empty());
  const fs::path dir = scratch_dir();
  const fs::path f = write(dir / "yaw.toml", kHead + yaw);
  const CliResult r = run_cli({"run", f.string(), "--dry-run"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(contains(r.err, "wiresim: warning: " + f.string() + ":5:1: key 'reference.goal'"))
      << r.err;
}

TEST(WrongButParses, BodyWeightBelow100NewtonsIsWarnedForGaitAndPassiveLoads) {
  auto warnings = [](const std::string& model, const std::string& weight) {
    return load_study_text(
               kHead + "[loads]\nmodel = \"" + model + "\"\nbody_weight = " + weight + "\n",
               "w.toml")
        .warnings;
  };
  for (const std::string model : {"gait", "passive"}) {
    const auto w = warnings(model, "80.0");
    ASSERT_EQ(w.size(), 1u) << model;
    EXPECT_EQ(w[0],
              "w.toml:5:1: key 'loads.body_weight': body weight 80 N is below 100 N: the weight "
              "is in newtons; was a mass in kg meant? (80 kg weighs 784.8 N)");
    EXPECT_TRUE(warnings(model, "800.0").empty()) << model;
  }
  // The paper's loads do not use the body weight.
  EXPECT_TRUE(warnings("paper", "80.0").empty());
}

// ----- unit vectors ----------------------------------------------------------------------------

std::string rails_with(const std::string& first_direction) {
  std::string t = "[geometry]\n";  // line 3
  const char* dirs[3] = {first_direction.c_str(), "[0.0, 1.0, 0.0]", "[0.0, 0.0, 1.0]"};
  for (int i = 0; i < 3; ++i)  // 5 lines each: rail i's direction at line 6 + 5 i
    t += "[[geometry.rail]]\norigin = [0.0, 0.0, 0.0]\ndirection = " + std::string(dirs[i]) +
         "\ntravel = [-3.0, 10.0]\nattachment = [0.0, 0.0, 0.0]\n";
  return t;
}

TEST(WrongButParses, DirectionsWithin1e5OfUnitLengthAreNormalisedBeyondTheMessageGivesTheVector) {
  // Five digits: |s| = 1.0000022 (within 1e-5): accepted, normalised to unit length.
  const Study s = load_study_text(kHead + rails_with("[0.70711, 0.70711, 0.0]"), "u.toml");
  const Vec3 d = s.base.geometry.rails[0].direction;
  EXPECT_NEAR(d.norm(), 1.0, 1e-15);
  EXPECT_NEAR(d[0], std::sqrt(0.5), 1e-15);
  EXPECT_EQ(d[0], d[1]);
  // Within 1e-6 (as accepted before) a direction is used exactly as written (bit for bit):
  // full precision, or nine digits as in data/rig_rails.toml (|s| - 1 = 3.3e-10).
  const Study exact = load_study_text(kHead + rails_with("[0.6, 0.8, 0.0]"), "u.toml");
  EXPECT_EQ(exact.base.geometry.rails[0].direction, Vec3(0.6, 0.8, 0.0));
  const Study nine =
      load_study_text(kHead + rails_with("[0.919734174, 0.392541781, 0.0]"), "u.toml");
  EXPECT_EQ(nine.base.geometry.rails[0].direction, Vec3(0.919734174, 0.392541781, 0.0));
  // |s| = 1.0001 is too far: the message gives the normalised vector to copy.
  expect_error(error_of(kHead + rails_with("[0.6, 0.80008, 0.0]")), "bad.toml", 6,
               "geometry.rail[0].direction",
               "not a unit vector (|s| = 1.0000640011519262, more than 1e-05 from 1); normalised "
               "it is [0.599961602, 0.800028797, 0]");
}

// ----- messages --------------------------------------------------------------------------------

TEST(WrongButParses, AKeyThatExistsButCannotBeSweptSaysSo) {
  const std::string sweep = "[[sweep]]\nkey = \"geometry.rail[0].origin\"\nvalues = [[0, 0, 1]]\n";
  expect_error(error_of(kHead + sweep), "bad.toml", 4, "sweep[0].key",
               "'geometry.rail[0].origin' cannot be swept: it is 'geometry.rail.origin' in one "
               "table of an array of tables, which a sweep does not set; sweep geometry.file over "
               "rail files instead");
  // Not "is not a study key" for any key of the table.
  expect_error(error_of(kHead + "[[sweep]]\nkey = \"study.name\"\nvalues = [\"x\"]\n"), "bad.toml",
               4, "sweep[0].key", "'study.name' cannot be swept");
}

// ----- unbounded inputs ------------------------------------------------------------------------

TEST(UnboundedInputs, ALoadTableMustBeARegularFileOfBoundedSize) {
  const fs::path dir = scratch_dir();
  const fs::path fifo = dir / "loads.fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0644), 0);
  const fs::path huge = dir / "huge.csv";
  write(huge, "t,fx,fy,fz,tx,ty,tz\n");
  fs::resize_file(huge, kMaxLoadTableBytes + 1);  // sparse: nothing is written
  struct Case {
    std::string table, message;
  };
  const std::vector<Case> cases = {
      {"/dev/zero",
       "cannot use the load table: /dev/zero: is not a regular file (it is a "
       "character device)"},
      {fifo.string(), "is not a regular file (it is a FIFO)"},
      {dir.string(), "is not a regular file (it is a directory)"},
      {huge.string(), "is larger than the limit of 67108864 bytes"},
  };
  for (const Case& c : cases) {
    const fs::path study =
        write(dir / "s.toml", kHead + "[loads]\nmodel = \"table\"\ntable = \"" + c.table + "\"\n");
    const auto t0 = std::chrono::steady_clock::now();
    try {
      load_study(study.string());
      ADD_FAILURE() << c.table << " was accepted";
    } catch (const StudyError& e) {
      expect_error(e, study.string(), 5, "loads.table", c.message);
    }
    EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 2.0);
    expect_cli_refuses(study, 5, "loads.table", c.message);
  }
}

TEST(UnboundedInputs, AnUnknownKeyOfAMegabyteIsAnsweredFastAndEchoedByItsStart) {
  const std::string key(1 << 20, 'q');
  const auto t0 = std::chrono::steady_clock::now();
  const StudyError e = error_of(kHead + "[loads]\n" + key + " = 1.0\n");
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(),
            5.0);  // it took 111 s
  EXPECT_EQ(e.line(), 4) << std::string(e.what()).substr(0, 300);
  EXPECT_LT(std::string(e.what()).size(), 600u);
  EXPECT_TRUE(contains(e.what(), "unknown key 'loads." + std::string(74, 'q') +
                                     "... (1048582 bytes)'; did you mean"))
      << e.what();
  // A sweep key of a megabyte too.
  const StudyError s = error_of(kHead + "[[sweep]]\nkey = \"" + key + "\"\nvalues = [1.0]\n");
  EXPECT_LT(std::string(s.what()).size(), 600u);
  EXPECT_TRUE(contains(s.what(), "... (1048576 bytes)' is not a study key")) << s.what();
  const fs::path dir = scratch_dir();
  expect_cli_refuses(write(dir / "k.toml", kHead + "[loads]\n" + key + " = 1.0\n"), 4,
                     "loads." + std::string(74, 'q') + "... (1048582 bytes)", "did you mean");
}

TEST(UnboundedInputs, AHugeValuesListIsRefusedBeforeItIsExpanded) {
  // 100,001 values: more than the run limit, refused at the list before any run is made.
  std::string values = "[1.0";
  for (int i = 0; i < 100000; ++i) values += ", 1.0";
  values += "]";
  const std::string text = kHead + "[[sweep]]\nkey = \"body.mass\"\nvalues = " + values + "\n";
  const StudyError e = error_of(text);
  expect_error(e, "bad.toml", 5, "sweep[0].values",
               "an array of 100001 values: more than 100000, the limit on the runs of a study");
  // The product of the axes is checked before the runs are built, too.
  std::string v400 = "[1.0";
  for (int i = 0; i < 399; ++i) v400 += ", 1.0";
  v400 += "]";
  expect_error(error_of(kHead + "[[sweep]]\nkey = \"body.mass\"\nvalues = " + v400 +
                        "\n[[sweep]]\nkey = \"loads.level\"\nrange = [0.0, 1.0, 400]\n"),
               "bad.toml", 6, "sweep[1]", "the sweep has more than 100000 runs");
  // A study file of more than 16 MiB (a 10^7-value list) is refused before it is parsed.
  const fs::path dir = scratch_dir();
  const fs::path big =
      write(dir / "big.toml", kHead + "[[sweep]]\nkey = \"body.mass\"\nvalues = [");
  fs::resize_file(big, (16u << 20) + 1);
  const CliResult r = run_cli({"run", big.string(), "--dry-run"});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_TRUE(contains(r.err, big.string() + ": cannot read the study file: is larger than the "
                                             "limit of 16777216 bytes"))
      << r.err;
  EXPECT_LT(r.seconds, 5.0);
  const fs::path list = write(dir / "list.toml", text);
  const CliResult l = run_cli({"run", list.string(), "--dry-run"});
  EXPECT_EQ(l.code, 2);
  EXPECT_TRUE(contains(l.err, list.string() + ":5:10: key 'sweep[0].values': an array of 100001"))
      << l.err;
}

TEST(UnboundedInputs, AHugeHorizonGetsAMemoryEstimateAndARefusal) {
  const std::string t = kHead + kReference + "[solver]\nhorizon = 2147483647\n";
  expect_error(error_of(t), "bad.toml", 8, "solver.horizon",
               "the stored series would take 1.18e+05 GiB (2.147e+11 samples every 0.01 s x 74 "
               "values x 8 bytes), more than the limit of 1 GiB per run; shorten "
               "solver.horizon, raise output.interval or store fewer output.channels");
  // The same horizon storing one channel every 1000 s is within the limit.
  EXPECT_NO_THROW(
      load_study_text(t + "[output]\ninterval = 1000.0\nchannels = [\"t\", \"e\"]\n", "ok.toml"));
  const fs::path dir = scratch_dir();
  expect_cli_refuses(write(dir / "h.toml", t), 8, "solver.horizon", "GiB", "run");
}

// ----- ranges of the field table (defect 6) and the smaller defects (8) ------------------------

TEST(FieldRanges, HorizonAndOutputIntervalAreBoundedSoTheGridIndexCannotOverflow) {
  // An interval of 9e15 s overflowed std::lround: now the horizon it needs is out of range.
  expect_error(error_of(kHead + "[solver]\nhorizon = 1e16\n[output]\ninterval = 9e15\n"),
               "bad.toml", 4, "solver.horizon", "must be in [0.001, 1e+12], found 1e+16");
  expect_error(error_of(kHead + "[output]\ninterval = 2e12\n"), "bad.toml", 4, "output.interval",
               "must be in (0, 1e+12], found 2e+12");
  // duration = horizon = 1e-6 ran "ok" with t_end = 0: a horizon below one 1 ms grid step.
  expect_error(
      error_of(kHead + "[reference]\nstart = [0.5, 1, 1, 0, 0, 0]\ngoal = [1, 1.5, 1, 0, 0, 0]\n"
                       "duration = 1e-6\n[solver]\nhorizon = 1e-6\n"),
      "bad.toml", 8, "solver.horizon", "must be in [0.001, 1e+12], found 1e-06");
  const fs::path dir = scratch_dir();
  expect_cli_refuses(write(dir / "i.toml", kHead + "[output]\ninterval = 2e12\n"), 4,
                     "output.interval", "must be in (0, 1e+12]");
}

TEST(SmallerDefects, AProcFileAsRailFileNamesTheRailFileAndTheStudysKeyAndLine) {
  const fs::path dir = scratch_dir();
  // /proc/version: a "regular file" of size 0 that toml++ could not open; read in full now and
  // refused as TOML at its own line, with the study's geometry.file and line.
  const fs::path study = write(dir / "p.toml", kHead + "[geometry]\nfile = \"/proc/version\"\n");
  try {
    load_study(study.string());
    FAIL() << "accepted";
  } catch (const StudyError& e) {
    EXPECT_EQ(e.file(), "/proc/version") << e.what();
    EXPECT_EQ(e.line(), 1) << e.what();
    EXPECT_TRUE(contains(e.what(),
                         "(in the rail file named by geometry.file at " + study.string() + ":4:1)"))
        << e.what();
  }
  // An empty rail file: "missing [[rail]]" with both places too.
  write(dir / "empty.toml", "");
  const fs::path s2 = write(dir / "e.toml", kHead + "[geometry]\nfile = \"empty.toml\"\n");
  const CliResult r = run_cli({"check", s2.string()});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(contains(r.err, (dir / "empty.toml").string() + ":1:1: key 'rail': missing required "
                                                              "key 'rail'"))
      << r.err;
  EXPECT_TRUE(contains(r.err, "geometry.file at " + s2.string() + ":4:1")) << r.err;
  // A rail file that is a device is refused at the study's key.
  const fs::path s3 = write(dir / "z.toml", kHead + "[geometry]\nfile = \"/dev/zero\"\n");
  expect_cli_refuses(s3, 4, "geometry.file",
                     "cannot read the rail file '/dev/zero' (/dev/zero): is not a regular file");
}

TEST(SmallerDefects, AFileIncludedTwiceIsNamedAsSuch) {
  const fs::path dir = scratch_dir();
  write(dir / "d.toml", "\n[body]\nmass = 12.0\n");
  const fs::path twice = write(dir / "s.toml", "include = [\"d.toml\", \"d.toml\"]\n" + kHead);
  try {
    load_study(twice.string());
    FAIL() << "accepted";
  } catch (const StudyError& e) {
    expect_error(e, twice.string(), 1, "include",
                 "'d.toml' (" + (dir / "d.toml").string() +
                     ") is included twice: it is already included at " + twice.string() +
                     ":1:12; include each file once");
  }
  // Through two other includes (a diamond) it is named the same way.
  write(dir / "b.toml", "include = \"d.toml\"\n");
  write(dir / "c.toml", "include = \"d.toml\"\n");
  const fs::path diamond = write(dir / "t.toml", "include = [\"b.toml\", \"c.toml\"]\n" + kHead);
  const CliResult r = run_cli({"check", diamond.string()});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(contains(r.err, (dir / "c.toml").string() + ":1:1: key 'include': 'd.toml'"))
      << r.err;
  EXPECT_TRUE(contains(
      r.err, "is included twice: it is already included at " + (dir / "b.toml").string() + ":1:1"))
      << r.err;
  EXPECT_FALSE(contains(r.err, "set both here")) << r.err;
}

// ----- numbers that lie (defect 5) -------------------------------------------------------------

Scenario short_run() {
  Scenario s = paper_scenario();
  s.reference.goal << 1.0, 1.5, 1.0, 0.0, 0.0, 0.0;
  s.reference.duration = 1.0;
  s.solver.horizon = 1.0;
  return s;
}

void expect_non_finite(const Scenario& s, const std::string& part) {
  const RunResult r = simulate(s);
  EXPECT_EQ(r.summary.status, RunStatus::non_finite) << r.summary.message;
  EXPECT_TRUE(contains(r.summary.message, part)) << r.summary.message;
  EXPECT_EQ(r.summary.t_end, 0.0);
  // The summary never claims a tension it did not see.
  EXPECT_NE(r.summary.assumptions.min_tension, 0.0);
}

TEST(NumbersThatLie, NaNOrInfInARunEndsItWithStatusNonFiniteAndTheReason) {
  {  // coincident attachments: B is singular
    Scenario s = short_run();
    for (auto& a : s.geometry.attachments) a = Vec3(0.0, 0.0, 0.3);
    expect_non_finite(s, "cond(B) = ");
  }
  {  // parallel rails
    Scenario s = short_run();
    for (auto& r : s.geometry.rails) r.direction = Vec3(1.0, 0.0, 0.0);
    expect_non_finite(s, "the wire matrix B is singular or out of numeric range");
  }
  {  // rails 1e200 m away (status ok with worst_condition = inf before)
    Scenario s = short_run();
    for (auto& r : s.geometry.rails) r.origin += Vec3(1e200, 0.0, 0.0);
    expect_non_finite(s, "at t = 0 s");
  }
  {  // a start at x = 1e308: the pose is out of numeric range
    Scenario s = short_run();
    s.initial.pose_offset[0] = 1e308;
    expect_non_finite(s, "|e_x| = inf at t = 0 s: the pose is out of numeric range (q = (1e+308");
  }
  {  // the reference itself starting at x = 1e308: the wires are out of numeric range
    Scenario s = short_run();
    s.reference.start[0] = 1e308;
    expect_non_finite(s, "at t = 0 s");
  }
  {  // a normal run is not touched
    const RunResult ok = simulate(short_run());
    EXPECT_EQ(ok.summary.status, RunStatus::ok) << ok.summary.message;
    EXPECT_TRUE(std::isfinite(ok.summary.assumptions.min_tension));
  }
}

TEST(NumbersThatLie, TheCliExitsThreeAndTheFileRecordsNonFiniteWithoutAZeroTension) {
  const fs::path dir = scratch_dir();
  std::string t = kHead + kReference + "[solver]\nhorizon = 2.0\n[geometry]\n";
  for (int i = 0; i < 3; ++i)
    t += "[[geometry.rail]]\norigin = [0.0, 0.0, 3.0]\ndirection = [1.0, 0.0, 0.0]\n"
         "travel = [-3.0, 10.0]\nattachment = [0.0, 0.0, 0.3]\n";
  const fs::path study = write(dir / "par.toml", t);
  const fs::path out = dir / "par.h5";
  const CliResult r = run_cli({"run", study.string(), "-o", out.string()});
  EXPECT_EQ(r.code, 3) << r.out << r.err;
  EXPECT_TRUE(contains(r.out, "non_finite")) << r.out;
  // Coincident rails and attachments: B has a zero pivot, and its condition number is inf.
  EXPECT_TRUE(contains(r.out, "cond(B) = inf at t = 0 s")) << r.out;
  const StudyFileContents f = read_study_file(out.string());
  ASSERT_EQ(f.runs.size(), 1u);
  EXPECT_EQ(f.runs[0].status, RunStatus::non_finite);
  EXPECT_TRUE(std::isnan(f.runs[0].assumptions.min_tension));  // no tension was seen
}

// ----- rerunning one run of a results file ("Also") --------------------------------------------

TEST(RerunOneRun, ARunOfAResultsFileIsRerunFromItsStoredStudyWithEveryChannel) {
  const fs::path dir = scratch_dir();
  const std::string t = kHead + kReference + "[solver]\nhorizon = 2.0\n" +
                        "[loads]\nmodel = \"gait\"\nbody_weight = 800.0\n" +
                        "[[sweep]]\nkey = \"loads.level\"\nvalues = [0.2, 0.6, 1.0]\n";
  const fs::path study = write(dir / "s.toml", t);
  const fs::path all = dir / "all.h5";
  ASSERT_EQ(run_cli({"run", study.string(), "-o", all.string(), "-q"}).code, 0);
  fs::remove(study);  // only the results file is left
  const fs::path one = dir / "one.h5";
  const CliResult r =
      run_cli({"run", all.string(), "--run", "run-00001", "-o", one.string(), "-q"});
  ASSERT_EQ(r.code, 0) << r.err;
  const StudyFileContents a = read_study_file(all.string());
  const StudyFileContents b = read_study_file(one.string());
  ASSERT_EQ(b.runs.size(), 1u);
  EXPECT_EQ(b.runs[0].id, "run-00001");
  ASSERT_EQ(b.swept.size(), 1u);
  EXPECT_EQ(b.swept[0].at(0).second, "0.6");
  // The same run, the same numbers.
  EXPECT_EQ(b.runs[0].metrics.rms_position, a.runs[1].metrics.rms_position);
  EXPECT_EQ(b.runs[0].metrics.max_attitude, a.runs[1].metrics.max_attitude);
  EXPECT_EQ(b.runs[0].assumptions.min_tension, a.runs[1].assumptions.min_tension);
  EXPECT_EQ(b.runs[0].stats.steps, a.runs[1].stats.steps);
  // The study text is the stored one, with a comment saying which run this file holds.
  EXPECT_EQ(b.provenance.study_text.rfind(a.provenance.study_text, 0), 0u);
  EXPECT_TRUE(contains(b.provenance.study_text, "# wiresim run --run run-00001"));
  EXPECT_NE(b.provenance.study_hash, a.provenance.study_hash);
  // Every channel is stored (the sweep stored t, e, tension, trolley): q and cond_B are there.
  auto has = [](const fs::path& f, const std::string& object) {
    const hid_t h = H5Fopen(f.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    const bool yes = h >= 0 && H5Lexists(h, object.c_str(), H5P_DEFAULT) > 0;
    if (h >= 0) H5Fclose(h);
    return yes;
  };
  EXPECT_FALSE(has(all, "/runs/run-00001/series/q"));
  for (const char* c : {"q", "q_d", "u", "cond_B", "tension"})
    EXPECT_TRUE(has(one, std::string("/runs/run-00001/series/") + c)) << c;
  const CliResult verify = run_cli({"inspect", one.string(), "--verify"});
  EXPECT_EQ(verify.code, 0) << verify.err;
  // A run the study does not have.
  const CliResult bad =
      run_cli({"run", all.string(), "--run", "run-00009", "-o", (dir / "x.h5").string()});
  EXPECT_EQ(bad.code, 2);
  EXPECT_TRUE(contains(bad.err,
                       "--run run-00009: study 't' has no such run (3 runs, run-00000 to "
                       "run-00002"))
      << bad.err;
  EXPECT_FALSE(fs::exists(dir / "x.h5"));
}

}  // namespace
}  // namespace wiresim
