// @file temp_dir.h
// @brief TempDir: a fresh directory under the system's temporary directory for one test,
//        removed with everything in it when the test's scope ends (also when an ASSERT
//        returns early or the test throws).
//
// Why: ctest runs every test in its own process (gtest_discover_tests), up to nproc of them
// at once. Directories named by process alone and removed only on the success path, or not
// at all, were left behind by every run: /tmp held 1,649 empty decant_bad_input_<pid> and
// 284 decant_bad_cli_<pid> directories and 26 copies of each VDB test's frames after the
// sessions' test runs. Fixed names shared by the tests of one file could also be written by
// two of its tests at once.
#pragma once

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <string>
#include <system_error>

namespace decant::test {

class TempDir {
 public:
  // $TMPDIR/decant_<name>_<pid>_<k>: the pid keeps concurrent test processes apart, k two
  // TempDirs of one process.
  explicit TempDir(const std::string& name) {
    static std::atomic<int> made{0};
    path_ = std::filesystem::temp_directory_path() /
            ("decant_" + name + "_" + std::to_string(::getpid()) + "_" + std::to_string(++made));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ignored;  // a destructor must not throw; a leftover is only litter
    std::filesystem::remove_all(path_, ignored);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::filesystem::path& p) const { return path_ / p; }

 private:
  std::filesystem::path path_;
};

}  // namespace decant::test
