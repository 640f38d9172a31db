// The test programs' temporary files are this process's, named after its pid
// (temp_directory_path() / PREFIX + pid). ctest runs every TEST in a process of its own, so
// without this each suite run left about 40 entries (tens of MB) in /tmp. At the end of the
// program every such entry of this process is removed; a test that adds a prefix adds it to
// kPrefixes. Whatever else still names this process then (a prefix kPrefixes lacks) fails the
// program, naming the entry.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

namespace {

namespace fs = std::filesystem;

// Every per-process temporary name of tests/ (cli_run.hpp, test_hostile, test_output_safety,
// test_limits, test_summary_columns, test_golden, test_cli_check, test_loads, test_study,
// test_tuner, test_batch).
constexpr std::array<std::string_view, 14> kPrefixes{
    "wiresim_cli_",         "wiresim_hostile_",      "wiresim_test_safety_",
    "wiresim_test_limits_", "summary-cols-ideal-",   "summary-cols-rig-",
    "check-brief-up-",      "sweep-warn-",           "golden-tampered-",
    "wiresim_cli_check_",   "wiresim_loads_",        "wiresim_study_",
    "wiresim_tuner_",       "wiresim_test_batch_"};

void remove_this_process_entries(const fs::path& dir) {
  const std::string pid = std::to_string(::getpid());
  for (const std::string_view prefix : kPrefixes)
    for (const char* suffix : {"", ".h5"}) {
      std::error_code ec;
      fs::remove_all(dir / (std::string(prefix) + pid + suffix), ec);
    }
}

// The entries of `dir` that name process `pid`: the pid after '-' or '_', not followed by a
// digit (wiresim_cli_123, golden-123-name, x_123.h5; not run-00123 or x_1234).
std::vector<std::string> entries_naming(const fs::path& dir, const std::string& pid) {
  std::vector<std::string> out;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    for (std::size_t at = name.find(pid); at != std::string::npos; at = name.find(pid, at + 1)) {
      const bool after_separator = at > 0 && (name[at - 1] == '-' || name[at - 1] == '_');
      const std::size_t next = at + pid.size();
      const bool whole = next == name.size() || !std::isdigit(static_cast<unsigned char>(name[next]));
      if (after_separator && whole) {
        out.push_back(it->path().string());
        break;
      }
    }
  }
  return out;
}

class ThisProcessTempFiles : public ::testing::Environment {
 public:
  void TearDown() override {
    const std::string pid = std::to_string(::getpid());
    std::set<fs::path> dirs;  // TempDir() is usually temp_directory_path(): each once
    for (const fs::path& dir : {fs::temp_directory_path(), fs::path(::testing::TempDir())}) {
      std::error_code ec;
      const fs::path canonical = fs::weakly_canonical(dir, ec);
      if (!dirs.insert(ec ? dir : canonical).second) continue;
      remove_this_process_entries(dir);
      // What is still there was written under a name kPrefixes does not know (or by a test
      // that did not remove its own): it would gather in /tmp run after run.
      for (const std::string& left : entries_naming(dir, pid))
        ADD_FAILURE() << "a test of this process left " << left
                      << " (remove it, or add its prefix to kPrefixes)";
    }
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

// The end-of-process check finds what names this process under a prefix it does not know, and
// nothing of another process or that merely contains the digits.
TEST(TempCleanup, EntriesNamingThisProcessAreFoundWhateverTheirPrefix) {
  const fs::path root =
      fs::temp_directory_path() / ("wiresim_cleanup_check_" + std::to_string(::getpid()));
  fs::remove_all(root);
  fs::create_directories(root);
  const std::string pid = std::to_string(::getpid());
  const std::string other = std::to_string(::getpid() + 1);
  for (const std::string& name :
       {"unknown_" + pid, "golden-" + pid + "-paper", "x-" + pid + ".h5", "y_" + pid + "0",
        "run-0" + pid, "z" + pid, "unknown_" + other})
    std::ofstream(root / name) << "x";
  std::vector<std::string> found = entries_naming(root, pid);
  std::sort(found.begin(), found.end());
  const std::vector<std::string> expected{(root / ("golden-" + pid + "-paper")).string(),
                                          (root / ("unknown_" + pid)).string(),
                                          (root / ("x-" + pid + ".h5")).string()};
  EXPECT_EQ(found, expected);
  fs::remove_all(root);
}

}  // namespace
