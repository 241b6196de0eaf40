// `decant scale` (issue 8): its contract on the smallest study it accepts (one particle
// count, one thread count, 2 steps: ~1 s): exit 0, a CSV row per point with the figures,
// both plots, and a JSON summary; a bad range is a usage error.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "run_decant.h"

using decant::test::DecantRun;
using decant::test::run_decant;

namespace {}  // namespace

TEST(ScaleCli, SmallestStudyWritesCsvPlotsAndSummary) {
  const auto dir = std::filesystem::temp_directory_path() / ("decant_scale_" + std::to_string(::getpid()));
  const DecantRun r = run_decant("--quiet scale --min-particles 1e4 --max-particles 1e4 --points 1 --steps 2 --repeats 1 "
                           "--threads-list 1 --out " + dir.string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("\"points\""), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"tolerance\""), std::string::npos) << r.out;
  std::ifstream csv(dir / "scale.csv");
  std::string header, row, extra;
  ASSERT_TRUE(std::getline(csv, header));
  EXPECT_NE(header.find("us_per_particle_step"), std::string::npos) << header;
  EXPECT_NE(header.find("parallel_efficiency"), std::string::npos) << header;
  ASSERT_TRUE(std::getline(csv, row));
  EXPECT_FALSE(std::getline(csv, extra) && !extra.empty()) << "one point, one row";
  EXPECT_GT(std::filesystem::file_size(dir / "scale_time.png"), 1000u);
  EXPECT_GT(std::filesystem::file_size(dir / "scale_memory.png"), 1000u);
  std::filesystem::remove_all(dir);
}

TEST(ScaleCli, InvertedRangeFails) {
  const DecantRun r = run_decant("--quiet scale --min-particles 1e5 --max-particles 1e4 --out /tmp/decant_scale_bad");
  EXPECT_NE(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("--min-particles"), std::string::npos) << r.out;
}
