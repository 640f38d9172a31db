// The test programs' temporary files are this process's, named after its pid
// (temp_directory_path() / PREFIX + pid). ctest runs every TEST in a process of its own, so
// without this each suite run left about 40 entries (tens of MB) in /tmp. At the end of the
// program every such entry of this process is removed; a test that adds a prefix adds it to
// kPrefixes.
#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <system_error>

namespace {

namespace fs = std::filesystem;

// Every per-process temporary name of tests/ (cli_run.hpp, test_hostile, test_output_safety,
// test_limits, test_summary_columns, test_golden, test_cli_check, test_loads, test_study,
// test_tuner; test_batch removes its own).
constexpr std::array<std::string_view, 13> kPrefixes{
    "wiresim_cli_",         "wiresim_hostile_",      "wiresim_test_safety_",
    "wiresim_test_limits_", "summary-cols-ideal-",   "summary-cols-rig-",
    "check-brief-up-",      "sweep-warn-",           "golden-tampered-",
    "wiresim_cli_check_",   "wiresim_loads_",        "wiresim_study_",
    "wiresim_tuner_"};

void remove_this_process_entries(const fs::path& dir) {
  const std::string pid = std::to_string(::getpid());
  for (const std::string_view prefix : kPrefixes)
    for (const char* suffix : {"", ".h5"}) {
      std::error_code ec;
      fs::remove_all(dir / (std::string(prefix) + pid + suffix), ec);
    }
}

class ThisProcessTempFiles : public ::testing::Environment {
 public:
  void TearDown() override {
    remove_this_process_entries(fs::temp_directory_path());
    remove_this_process_entries(fs::path(::testing::TempDir()));
  }
};
[[maybe_unused]] ::testing::Environment* const kThisProcessTempFiles =
    ::testing::AddGlobalTestEnvironment(new ThisProcessTempFiles);

TEST(TempCleanup, RemovesEveryPrefixOfThisProcessAndNothingElse) {
  const fs::path root =
      fs::temp_directory_path() / ("wiresim_cleanup_check_" + std::to_string(::getpid()));
  fs::remove_all(root);
  fs::create_directories(root);
  const std::string pid = std::to_string(::getpid());
  for (const std::string_view prefix : kPrefixes) {
    fs::create_directories(root / (std::string(prefix) + pid) / "inner");
    std::ofstream(root / (std::string(prefix) + pid + ".h5")) << "x";
  }
  const fs::path other = root / ("wiresim_cli_" + std::to_string(::getpid() + 1));
  fs::create_directories(other);
  remove_this_process_entries(root);
  std::size_t left = 0;
  for (const auto& e : fs::directory_iterator(root)) {
    ++left;
    EXPECT_EQ(e.path(), other) << "left behind: " << e.path();
  }
  EXPECT_EQ(left, 1u);  // only another process's entry
  fs::remove_all(root);
}

}  // namespace
