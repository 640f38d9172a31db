// The work directory is created safely by processes racing to do it (shards, MPI ranks, array
// tasks on one file system): exactly one publishes study.hash, none fails, and every file is
// whole. With the former shared "study.hash.part" name, racing writers renamed each other's
// file away (an exception "cannot rename") or truncated it.
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <thread>
#include <vector>

#include "wiresim/work_dir.hpp"

namespace fs = std::filesystem;

namespace wiresim {
namespace {

std::string read_all(const fs::path& p) {
  std::ifstream f(p);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

TEST(WorkDirectory, RacingProcessesCreateItOnceAndWhole) {
  const fs::path root = fs::path(::testing::TempDir()) / ("wiresim_wd_" + std::to_string(getpid()));
  fs::remove_all(root);
  const std::string text(100000, 'x');  // long enough for a torn write to show
  for (int trial = 0; trial < 40; ++trial) {
    const fs::path dir = root / ("trial" + std::to_string(trial)) / "out.h5.d";
    std::atomic<int> created{0}, errors{0};
    std::atomic<bool> go{false};
    std::vector<std::thread> threads;
    for (int t = 0; t < 6; ++t)
      threads.emplace_back([&] {
        while (!go.load()) {
        }
        try {
          created += prepare_work_directory(dir.string(), text, "0123abcd", true) ? 1 : 0;
        } catch (const std::exception&) {
          ++errors;
        }
      });
    go = true;
    for (auto& t : threads) t.join();
    EXPECT_EQ(errors.load(), 0) << "trial " << trial;
    EXPECT_EQ(created.load(), 1) << "trial " << trial;
    EXPECT_EQ(read_all(dir / "study.hash"), "0123abcd\n");
    EXPECT_EQ(read_all(dir / "study.toml"), text);
    int leftovers = 0;
    for (const auto& e : fs::directory_iterator(dir))
      leftovers += e.path().filename().string().find(".part") != std::string::npos;
    EXPECT_EQ(leftovers, 0) << "private files are removed";
  }
  fs::remove_all(root);
}

TEST(WorkDirectory, AnotherStudyOrAMissingResumeIsRefused) {
  const fs::path dir =
      fs::path(::testing::TempDir()) / ("wiresim_wd2_" + std::to_string(getpid())) / "o.h5.d";
  fs::remove_all(dir.parent_path());
  EXPECT_TRUE(prepare_work_directory(dir.string(), "a", "1111", false));
  EXPECT_FALSE(prepare_work_directory(dir.string(), "a", "1111", true));  // resume: taken up
  try {
    prepare_work_directory(dir.string(), "a", "1111", false);
    ADD_FAILURE() << "an existing work directory without --resume must be refused";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("pass --resume"), std::string::npos) << e.what();
  }
  try {
    prepare_work_directory(dir.string(), "b", "2222", true);
    ADD_FAILURE() << "another study's work directory must be refused";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("belongs to another study"), std::string::npos);
  }
  fs::remove_all(dir.parent_path());
}

}  // namespace
}  // namespace wiresim
