#include "io/atomic_file.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "kernels/error.h"
#include "tests/temp_dir.h"

namespace fs = std::filesystem;

namespace {
std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
}  // namespace

TEST(AtomicFile, WritesWholeFile) {
  const decant::test::TempDir tmp("io_whole");
  const fs::path& d = tmp.path();
  decant::io::write_text_atomically(d / "a.txt", "hello\n");
  EXPECT_EQ(slurp(d / "a.txt"), "hello\n");
  // Exactly one file: the temporary is gone.
  EXPECT_EQ(std::distance(fs::directory_iterator(d), fs::directory_iterator()), 1);
}

TEST(AtomicFile, FailureLeavesOldContentAndNoTemporary) {
  const decant::test::TempDir tmp("io_fail");
  const fs::path& d = tmp.path();
  decant::io::write_text_atomically(d / "a.txt", "old");
  EXPECT_THROW(decant::io::write_file_atomically(d / "a.txt",
                                                 [](std::ostream& os) {
                                                   os << "half";
                                                   throw std::runtime_error("boom");
                                                 }),
               std::runtime_error);
  EXPECT_EQ(slurp(d / "a.txt"), "old");
  EXPECT_EQ(std::distance(fs::directory_iterator(d), fs::directory_iterator()), 1);
}

TEST(AtomicFile, UnwritableDirectoryNamesThePath) {
  try {
    decant::io::write_text_atomically("/nonexistent-dir/x.txt", "x");
    FAIL();
  } catch (const decant::Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent-dir/x.txt"), std::string::npos);
  }
}

// A bare file name (no folder part): the folder synced after the rename is the working
// directory. Checks the path without a parent; fsync itself cannot be observed from here
// (its cost is measured in the README, "Reliability").
TEST(AtomicFile, BareFileNameWritesIntoTheWorkingDirectory) {
  const decant::test::TempDir tmp("io_bare");
  const fs::path& d = tmp.path();
  const fs::path cwd = fs::current_path();
  fs::current_path(d);
  EXPECT_NO_THROW(decant::io::write_text_atomically("b.txt", "bare\n"));
  fs::current_path(cwd);
  EXPECT_EQ(slurp(d / "b.txt"), "bare\n");
  EXPECT_EQ(std::distance(fs::directory_iterator(d), fs::directory_iterator()), 1);
}
