// `decant converge` (issue 8, the paper's Figure 12): its contract on the small test pour
// at three coarse resolutions (16, 8, 4 mm spacing: ~30 to ~1400 particles, 121 steps:
// seconds), along a trajectory written here (joint 7 turns the held glass over in 0.8 s,
// so the liquid falls out; no optimization): exit 0, the CSVs with a row per run and frame,
// both plots, the JSON summary with one ratio per pair of runs below the finest; bad
// options are usage errors.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "run_decant.h"
#include "tests/temp_dir.h"

namespace {
using decant::test::run_decant;
using decant::test::StderrTo;
const std::string kScene = std::string(DECANT_TEST_DATA_DIR) + "/scenes/small_pour.json";

// small_pour's q_1 (its /robot/start) with joint 7 turned by up to 2.2 rad: 121 rows, dt 0.01 s.
void write_tipping_trajectory(const std::filesystem::path& csv) {
  const double q1[7] = {-0.073107, 1.254208, 0.498040, -0.921704, 0.780916, 1.994395, 1.020278};
  std::ofstream f(csv);
  f << "time,iiwa_joint_1,iiwa_joint_2,iiwa_joint_3,iiwa_joint_4,iiwa_joint_5,iiwa_joint_6,iiwa_joint_7\n";
  for (int i = 0; i <= 120; ++i) {
    const double t = 0.01 * i, s = std::min(1.0, t / 0.8);
    f << t;
    for (int j = 0; j < 7; ++j) f << ',' << q1[j] + (j == 6 ? 2.2 * s * s * (3 - 2 * s) : 0.0);
    f << '\n';
  }
}
}  // namespace

TEST(ConvergeCliScene, ThreeCoarseRunsWriteCsvPlotsAndRatios) {
  const decant::test::TempDir tmp("converge");
  const auto dir = tmp / "out";  // written by the command
  std::filesystem::create_directories(dir);
  write_tipping_trajectory(dir / "tip.csv");
  const auto r = run_decant("--quiet --threads 2 converge --scene " + kScene + " --trajectory " +
                                  (dir / "tip.csv").string() +
                                  " --runs 3 --finest-spacing 0.004 --frame-every 20 --out " + dir.string(),
                              StderrTo::discard);
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j.at("runs").size(), 3u);
  EXPECT_EQ(j.at("ratios").size(), 1u);
  EXPECT_EQ(j.at("first_order_ratios_against_finest").size(), 1u);
  double previous = 0;
  for (const auto& run : j["runs"]) {
    for (const char* k : {"particle_spacing_m", "particles", "valid_streamlines", "mean_distance_to_finest_m"})
      EXPECT_TRUE(run.contains(k)) << k;
    // Halving the spacing gives about 8x the particles (at a few particles per run the
    // fill's discretization makes that anything from 3x to 30x).
    const double n = run["particles"].get<double>();
    if (previous > 0) {
      EXPECT_GT(n, 3 * previous);
      EXPECT_LT(n, 30 * previous);
    }
    previous = n;
    EXPECT_LE(run["valid_streamlines"].get<double>(), n);
  }
  EXPECT_DOUBLE_EQ(j["runs"][2]["mean_distance_to_finest_m"].get<double>(), 0.0);
  EXPECT_GT(j["runs"][0]["mean_distance_to_finest_m"].get<double>(), 0.0);
  // 121 steps, a surface every 20th: 6 frames per run.
  EXPECT_EQ(j["frames"].get<int>(), 6);
  std::ifstream csv(dir / "converge.csv");
  std::string line;
  int rows = -1;
  while (std::getline(csv, line))
    if (!line.empty()) ++rows;
  EXPECT_EQ(rows, 3 * 6);
  std::ifstream s(dir / "streamlines.csv");
  rows = -1;
  while (std::getline(s, line))
    if (!line.empty()) ++rows;
  EXPECT_EQ(rows, 3);
  EXPECT_GT(std::filesystem::file_size(dir / "converge.png"), 1000u);
  EXPECT_GT(std::filesystem::file_size(dir / "streamlines.png"), 1000u);
}

TEST(ConvergeCli, BadOptionsAreUsageErrors) {
  EXPECT_EQ(run_decant("converge --runs 1 --out /tmp/decant_converge_bad").code, 2);
  EXPECT_EQ(run_decant("converge --finest-spacing 0 --out /tmp/decant_converge_bad").code, 2);
  EXPECT_EQ(run_decant("converge --scene /nonexistent.json --out /tmp/decant_converge_bad").code, 2);
  EXPECT_FALSE(std::filesystem::exists("/tmp/decant_converge_bad"));
}
