// The test programs' temporary files are this process's, named after its pid
// (temp_directory_path() / NAME_PID..., NAME-PID...). ctest runs every TEST in a process of its
// own, so without this each suite run left about 40 entries (tens of MB) in /tmp. At the end of
// the program every entry of the temporary directory that names this process and was made while
// it ran is removed, whatever its prefix, and also when a test failed before removing its own.
//
// "Names this process": the pid after '-' or '_' and not followed by a digit (wiresim_cli_123,
// golden-123-paper, x_123.h5; not run-00123 or x_1234). "Made while it ran": the inode's change
// time is at or after the program's start (less a second for the file system's coarse clock),
// so that an entry of an earlier process that had the same pid (pids are reused: a suite makes
// about 430 processes, pid_max is 32768 here), or of the system (tmux-1000), is never touched.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <system_error>
#include <vector>

namespace {

namespace fs = std::filesystem;

double realtime_now() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// Set during static initialisation, before any test runs.
const double kProgramStart = realtime_now();

bool names_pid(const std::string& name, const std::string& pid) {
  for (std::size_t at = name.find(pid); at != std::string::npos; at = name.find(pid, at + 1)) {
    const bool after_separator = at > 0 && (name[at - 1] == '-' || name[at - 1] == '_');
    const std::size_t next = at + pid.size();
    const bool whole =
        next == name.size() || !std::isdigit(static_cast<unsigned char>(name[next]));
    if (after_separator && whole) return true;
  }
  return false;
}

// The entries of `dir` that name process `pid` and whose inode changed at or after `since`
// (seconds since the epoch).
std::vector<std::string> entries_of(const fs::path& dir, const std::string& pid, double since) {
  std::vector<std::string> out;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    if (!names_pid(it->path().filename().string(), pid)) continue;
    struct stat st {};
    if (::lstat(it->path().c_str(), &st) != 0) continue;
    const double changed =
        static_cast<double>(st.st_ctim.tv_sec) + 1e-9 * static_cast<double>(st.st_ctim.tv_nsec);
    if (changed >= since) out.push_back(it->path().string());
  }
  std::sort(out.begin(), out.end());
  return out;
}

void remove_entries_of(const fs::path& dir, const std::string& pid, double since) {
  for (const std::string& path : entries_of(dir, pid, since)) {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
}

class ThisProcessTempFiles : public ::testing::Environment {
 public:
  void TearDown() override {
    const std::string pid = std::to_string(::getpid());
    std::set<fs::path> dirs;  // TempDir() is usually temp_directory_path(): each once
    for (const fs::path& dir : {fs::temp_directory_path(), fs::path(::testing::TempDir())}) {
      std::error_code ec;
      const fs::path canonical = fs::weakly_canonical(dir, ec);
      if (dirs.insert(ec ? dir : canonical).second)
        remove_entries_of(dir, pid, kProgramStart - 1.0);
    }
  }
};
[[maybe_unused]] ::testing::Environment* const kThisProcessTempFiles =
    ::testing::AddGlobalTestEnvironment(new ThisProcessTempFiles);

// A scratch root of this test's own (it names this process: the cleanup at the end would remove
// it too).
fs::path check_root() {
  const fs::path root =
      fs::temp_directory_path() / ("wiresim_cleanup_check_" + std::to_string(::getpid()));
  fs::remove_all(root);
  fs::create_directories(root);
  return root;
}

TEST(TempCleanup, RemovesWhatNamesThisProcessWhateverItsPrefixAndNothingElse) {
  const fs::path root = check_root();
  const std::string pid = std::to_string(::getpid());
  const std::string other = std::to_string(::getpid() + 1);
  const std::vector<std::string> ours{"wiresim_cli_" + pid, "golden-" + pid + "-paper",
                                      "x-" + pid + ".h5", "unknown_prefix_" + pid};
  const std::vector<std::string> not_ours{"wiresim_cli_" + other, "y_" + pid + "0",
                                          "run-0" + pid, "z" + pid};
  for (const std::string& name : ours) fs::create_directories(root / name / "inner");
  for (const std::string& name : not_ours) std::ofstream(root / name) << "x";

  std::vector<std::string> expected;
  for (const std::string& name : ours) expected.push_back((root / name).string());
  std::sort(expected.begin(), expected.end());
  EXPECT_EQ(entries_of(root, pid, kProgramStart - 1.0), expected);

  remove_entries_of(root, pid, kProgramStart - 1.0);
  std::set<std::string> left;
  for (const auto& e : fs::directory_iterator(root)) left.insert(e.path().filename().string());
  EXPECT_EQ(left, std::set<std::string>(not_ours.begin(), not_ours.end()));
  fs::remove_all(root);
}

// An entry made before the program started (an earlier process with the same pid, or the
// system's) is not this process's, whatever its name.
TEST(TempCleanup, LeavesWhatWasThereBeforeTheProgramStarted) {
  const fs::path root = check_root();
  const std::string pid = std::to_string(::getpid());
  fs::create_directories(root / ("wiresim_cli_" + pid));
  // "Before": a start time an hour after the entry's change time.
  EXPECT_TRUE(entries_of(root, pid, realtime_now() + 3600.0).empty());
  remove_entries_of(root, pid, realtime_now() + 3600.0);
  EXPECT_TRUE(fs::exists(root / ("wiresim_cli_" + pid)));
  EXPECT_EQ(entries_of(root, pid, kProgramStart - 1.0).size(), 1u);
  fs::remove_all(root);
}

}  // namespace
