// The test programs' temporary directories: each is this process's, named after its pid, so
// that two suites at once do not collide; test_temp_cleanup.cpp removes whatever names the pid
// at the end of the program.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>

namespace wiresim::testing {

/// TMP/STEM_PID/NAME, emptied and created (NAME empty: TMP/STEM_PID itself, emptied).
inline std::filesystem::path scratch_dir(const std::string& stem, const std::string& name = "") {
  namespace fs = std::filesystem;
  fs::path dir = fs::temp_directory_path() / (stem + "_" + std::to_string(::getpid()));
  if (!name.empty()) dir /= name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

/// scratch_dir(STEM, the running test's name): one directory per test.
inline std::filesystem::path test_scratch_dir(const std::string& stem) {
  return scratch_dir(stem, ::testing::UnitTest::GetInstance()->current_test_info()->name());
}

}  // namespace wiresim::testing
