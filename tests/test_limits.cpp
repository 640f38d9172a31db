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
  const fs::path dir =
      fs::temp_directory_path() / ("wiresim_test_limits_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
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
