// Physical limits beside the solver status (issue 10, "Physical limits must count"): the
// per-run verdict of the ideal plant, the end-of-study report, --strict's exit code.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "wiresim/batch.hpp"
#include "wiresim/limits.hpp"
#include "wiresim/results_file.hpp"
#include "wiresim/simulation.hpp"
#include "scratch_dir.hpp"

namespace {

namespace fs = std::filesystem;

wiresim::RunSummary on_rails(const std::string& id) {
  wiresim::RunSummary s;
  s.id = id;
  s.assumptions.min_tension = 12.0;
  s.assumptions.trolley_min = wiresim::Vec3(0.0, 0.5, 1.0);
  s.assumptions.trolley_max = wiresim::Vec3(2.0, 3.0, 4.0);
  return s;
}

wiresim::Geometry rails() {
  wiresim::Geometry g;
  for (auto& r : g.rails) {
    r.travel_min = -3.0;
    r.travel_max = 10.0;
  }
  return g;
}

}  // namespace

TEST(Limits, IdealPlantVerdictNamesTheWireAndTrolleyAndTheOverrun) {
  const wiresim::Geometry g = rails();
  wiresim::RunSummary s = on_rails("run-00000");
  EXPECT_TRUE(wiresim::physical_limits(g, s).ok());
  EXPECT_EQ(wiresim::physical_limits(g, s).text(), "limits: ok");

  // Exactly on the limits is within them.
  s.assumptions.min_tension = 0.0;
  s.assumptions.trolley_max(2) = 10.0;
  s.assumptions.trolley_min(0) = -3.0;
  EXPECT_TRUE(wiresim::physical_limits(g, s).ok());

  s.assumptions.min_tension = -504.2;
  s.assumptions.min_tension_wire = 2;
  s.assumptions.trolley_max(2) = 10.99;
  s.assumptions.trolley_min(0) = -3.25;
  const wiresim::LimitsVerdict v = wiresim::physical_limits(g, s);
  ASSERT_EQ(v.violations.size(), 3u);
  EXPECT_EQ(v.violations[0].limit, "wire_push");
  EXPECT_EQ(v.violations[0].index, 2);
  EXPECT_DOUBLE_EQ(v.violations[0].amount, 504.2);
  EXPECT_NEAR(v.violations[2].amount, 0.99, 1e-12);
  EXPECT_EQ(v.text(),
            "limits: violated (wire 3 pushes -504 N; trolley 1 below λmin by 0.25 m; trolley 3 "
            "beyond λmax by 0.99 m)");

  // A run that never recorded its extents (failed before the first sample) breaks nothing.
  wiresim::RunSummary none;
  EXPECT_TRUE(wiresim::physical_limits(g, none).ok());
}

TEST(Limits, StudyReportCountsRunsAndNamesTheWorst) {
  const wiresim::Geometry g = rails();
  std::vector<std::string> ids;
  std::vector<wiresim::LimitsVerdict> verdicts;
  const double overrun[] = {0.0, 0.5, 0.99, 0.2, 0.0};
  for (int i = 0; i < 5; ++i) {
    wiresim::RunSummary s = on_rails("run-0000" + std::to_string(i));
    s.assumptions.trolley_max(2) = 10.0 + overrun[i];
    if (i == 3) {
      s.assumptions.min_tension = -80.0;
      s.assumptions.min_tension_wire = 0;
    }
    ids.push_back(s.id);
    verdicts.push_back(wiresim::physical_limits(g, s));
  }
  const auto lines = wiresim::limits_report(ids, verdicts, 6);
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines[0], "3/6 runs: trolley 3 beyond λmax by up to 0.99 m (worst run-00002)");
  EXPECT_EQ(lines[1], "1/6 runs: wire 1 pushes by up to 80 N (worst run-00003)");
}

TEST(Limits, ElasticPlantVerdictCountsSlackStopsClippedAndUnrealisableCommands) {
  const wiresim::Geometry g = rails();
  wiresim::RunSummary s = on_rails("run-00000");
  s.rig.present = true;
  // the ideal plant's items do not apply on the elastic plant (it cannot push or leave the
  // travel): a negative commanded tension there is a clipped command
  s.assumptions.min_tension = -40.0;
  EXPECT_TRUE(wiresim::physical_limits(g, s).ok()) << wiresim::physical_limits(g, s).text();
  s.rig.slack_events[1] = 2;
  s.rig.slack_time[1] = 0.125;
  s.rig.arrivals[0] = 1;
  s.rig.stop_time[0] = 0.5;
  s.rig.clipped_intervals[2] = 1;
  s.rig.clipped_time[2] = 0.02;
  s.rig.unrealisable_intervals[2] = 3;
  const wiresim::LimitsVerdict v = wiresim::physical_limits(g, s);
  ASSERT_EQ(v.violations.size(), 4u);
  EXPECT_EQ(v.text(),
            "limits: violated (trolley 1 at its rail end for 0.5 s; wire 2 slack for 0.125 s; "
            "wire 3's tension command clipped for 0.02 s; wire 3's command unrealisable 3 "
            "times)");
  // format-3 files recorded no unrealisable intervals (-1): not a violation
  s.rig.unrealisable_intervals[2] = -1;
  EXPECT_EQ(wiresim::physical_limits(g, s).violations.size(), 3u);

  const auto lines = wiresim::limits_report({"run-00000"}, {v}, 4);
  ASSERT_EQ(lines.size(), 4u);
  EXPECT_EQ(lines[0],
            "1/4 runs: wire 3's tension command clipped for up to 0.02 s (worst run-00000)");
  EXPECT_EQ(lines[1], "1/4 runs: wire 2 slack for up to 0.125 s (worst run-00000)");
  EXPECT_EQ(lines[2], "1/4 runs: trolley 1 at its rail end for up to 0.5 s (worst run-00000)");
  EXPECT_EQ(lines[3], "1/4 runs: wire 3's command unrealisable up to 3 times (worst run-00000)");
}

// On the engine: the robust law sampled at 1 kHz on the §11 rig goes slack within 30 ms and its
// commands turn unrealisable (docs/model.md); the verdict says so with the run's own figures,
// and the rig's continuous adaptive run breaks nothing.
TEST(Limits, ElasticRunsVerdictIsWhatTheRigDid) {
  const wiresim::Scenario ok = wiresim::rig_scenario(wiresim::ControllerKind::adaptive,
                                                     wiresim::SwitchRealisation::boundary_layer);
  const wiresim::RunResult good = wiresim::simulate(ok);
  EXPECT_TRUE(wiresim::physical_limits(ok.geometry, good.summary).ok())
      << wiresim::physical_limits(ok.geometry, good.summary).text();

  wiresim::Scenario bad =
      wiresim::rig_scenario(wiresim::ControllerKind::robust, wiresim::SwitchRealisation::sampled);
  bad.controller.sample_rate = 1000.0;
  bad.solver.horizon = 1.0;
  const wiresim::RunResult r = wiresim::simulate(bad);
  const wiresim::LimitsVerdict v = wiresim::physical_limits(bad.geometry, r.summary);
  int slack = 0, unrealisable = 0, unrealisable_events = 0;
  for (const wiresim::LimitViolation& x : v.violations) {
    if (x.limit == "slack") {
      ++slack;
      EXPECT_EQ(x.amount, r.summary.rig.slack_time[x.index]);
      EXPECT_GT(r.summary.rig.slack_events[x.index], 0);
    }
    if (x.limit == "unrealisable") ++unrealisable;
  }
  for (const wiresim::Event& e : r.summary.events)
    unrealisable_events += e.kind == wiresim::EventKind::unrealisable ? 1 : 0;
  EXPECT_GT(slack, 0) << v.text();
  EXPECT_GT(unrealisable_events, 0);
  EXPECT_GT(unrealisable, 0) << v.text();
  int intervals = 0;
  for (int i = 0; i < 3; ++i) intervals += r.summary.rig.unrealisable_intervals[i];
  // every unrealisable event opens an interval; an interval seen at an observation without its
  // event can only be one that opened at t = 0
  EXPECT_GE(intervals, 1);
  EXPECT_LE(intervals, unrealisable_events + 3);
}

namespace {

int run_cli(const std::vector<std::string>& args, const fs::path& out) {
  std::string cmd = std::string(WIRESIM_BINARY);
  for (const auto& a : args) cmd += " '" + a + "'";
  cmd += " > '" + out.string() + "' 2>&1";
  const int st = std::system(cmd.c_str());
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

std::string read_text(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

}  // namespace

// A study whose trolley leaves a deliberately short travel: `ok` for the solver, a violation
// for the plant; --strict makes it exit 4, without --strict it exits 0 and still reports.
TEST(Limits, StrictExitsFourOnViolationsAndTheReportNamesThem) {
  const fs::path dir = wiresim::testing::scratch_dir("wiresim_test_limits");
  // The paper rails (data/paper_rails.toml) with trolley 1's travel cut to [-3, 1.0] m.
  std::string rails_text = read_text(fs::path(WIRESIM_SOURCE_DIR) / "data/paper_rails.toml");
  const std::string full = "travel = [-3.0, 10.0]";
  ASSERT_NE(rails_text.find(full), std::string::npos);
  rails_text.replace(rails_text.find(full), full.size(), "travel = [-3.0, 1.0]");
  std::ofstream(dir / "short_rails.toml") << rails_text;
  std::ofstream(dir / "short.toml")
      << "[study]\nname = \"short\"\n\n[geometry]\nfile = \"short_rails.toml\"\n\n"
      << "[reference]\nstart = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]\n"
      << "goal = [1.0, 1.5, 1.0, 0.02, 0.05, 0.1]\nduration = 2.0\n\n[solver]\nhorizon = 2.0\n";
  const fs::path out = dir / "o.h5";
  const int plain = run_cli({"run", (dir / "short.toml").string(), "-o", out.string()}, dir / "a");
  const std::string a = read_text(dir / "a");
  ASSERT_EQ(plain, 0) << a;
  EXPECT_NE(a.find("limits: violated (trolley 1 beyond λmax by"), std::string::npos) << a;
  EXPECT_NE(a.find("physical limits: 1 of 1 runs violated them"), std::string::npos) << a;
  // The overrun printed is the run's own trolley_max minus the cut travel.
  const double lam = wiresim::read_study_file(out.string()).runs.at(0).assumptions.trolley_max(0);
  ASSERT_GT(lam, 1.0);
  char expected[128];
  std::snprintf(expected, sizeof expected,
                "1/1 runs: trolley 1 beyond λmax by up to %.2f m (worst run-00000)", lam - 1.0);
  EXPECT_NE(a.find(expected), std::string::npos) << a;
  // The same in the file: /summary's columns and the root attribute limits_report.
  const std::string csv = wiresim::summary_csv(out.string());
  for (const char* col : {"trolley_min_1", "trolley_max_3", "limits_ok", "limits"})
    EXPECT_NE(csv.find(col), std::string::npos) << col;
  EXPECT_NE(csv.find("limits: violated (trolley 1 beyond λmax by"), std::string::npos) << csv;
  {
    const hid_t f = H5Fopen(out.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    const hid_t at = H5Aopen(f, "limits_report", H5P_DEFAULT);
    ASSERT_GE(at, 0);
    const hid_t type = H5Aget_type(at);
    char* text = nullptr;
    ASSERT_TRUE(H5Tis_variable_str(type) > 0);
    ASSERT_GE(H5Aread(at, type, &text), 0);
    EXPECT_EQ(std::string(text), std::string(expected) + "\n");
    H5free_memory(text);
    H5Tclose(type);
    H5Aclose(at);
    H5Fclose(f);
  }
  const int strict = run_cli(
      {"run", (dir / "short.toml").string(), "-o", out.string(), "--force", "--strict", "-q"},
      dir / "b");
  EXPECT_EQ(strict, 4) << read_text(dir / "b");
  EXPECT_NE(read_text(dir / "b").find("1/1 runs: trolley 1"), std::string::npos);
  // The same study on the full travel breaks nothing, and --strict exits 0.
  const int fine = run_cli({"run", "-o", (dir / "paper.h5").string(), "--strict", "-q"}, dir / "c");
  EXPECT_EQ(fine, 0) << read_text(dir / "c");
  EXPECT_EQ(read_text(dir / "c").find("physical limits:"), std::string::npos);
}
