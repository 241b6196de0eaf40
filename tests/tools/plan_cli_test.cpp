// `decant plan SCENE --init-only --out DIR` on the bundled scene: files, summary, exit code.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "run_decant.h"
#include "tests/temp_dir.h"

using decant::test::DecantRun;

namespace {

// stderr dropped: stdout is one JSON document
DecantRun run_decant(const std::string& args) {
  return decant::test::run_decant(args, decant::test::StderrTo::discard);
}

const std::string kScene = std::string(DECANT_SOURCE_DIR) + "/bench/scenes/iiwa_bottle_glass.json";

// The CLI contract either way: feasible -> exit 0 and the trajectory files; infeasible ->
// exit 1, the reason in the summary, solve.json written and no trajectory. (On this scene
// pass 1 currently ends 2.8 cm from the target: see the issue-6 report.)
TEST(PlanCliScene, InitOnlyWritesTrajectoryAndRecords) {
  const decant::test::TempDir tmp("plan_cli");
  const auto dir = tmp / "out";  // written by the command
  const DecantRun r = run_decant("--quiet plan " + kScene + " --init-only --out " + dir.string());
  ASSERT_TRUE(r.code == 0 || r.code == 1) << r.out;
  const auto summary = nlohmann::json::parse(r.out);
  const bool feasible = summary.at("feasible").get<bool>();
  EXPECT_EQ(feasible, r.code == 0);
  std::ifstream sj(dir / "solve.json");
  ASSERT_TRUE(sj.good());
  const auto solve = nlohmann::json::parse(sj);
  ASSERT_FALSE(solve.at("passes").empty());
  const auto& it = solve.at("passes")[0].at("iterations");
  ASSERT_FALSE(it.empty());
  EXPECT_TRUE(it.back().contains("terms"));
  EXPECT_TRUE(it.back().contains("constraints"));
  if (feasible) {
    EXPECT_EQ(solve.at("passes").size(), 2u);
    std::ifstream csv(dir / "trajectory.csv");
    std::string header;
    std::getline(csv, header);
    EXPECT_EQ(header.rfind("time,iiwa_joint_1,", 0), 0u) << header;
    int rows = 0;
    for (std::string line; std::getline(csv, line);) ++rows;
    EXPECT_EQ(rows, 1501);
    EXPECT_TRUE(std::filesystem::exists(dir / "trajectory.json"));
  } else {
    EXPECT_NE(summary.at("infeasible").get<std::string>().find("infeasible"), std::string::npos);
    EXPECT_FALSE(std::filesystem::exists(dir / "trajectory.csv"));
  }
}

TEST(PlanCli, MissingSceneIsAUsageError) {
  const DecantRun r = run_decant("plan /nonexistent/scene.json --init-only --out /tmp/x");
  EXPECT_EQ(r.code, 2);
}

}  // namespace
