// `decant plan SCENE --init-only --out DIR` on the bundled scene: files, summary, exit code.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

namespace {

struct Run {
  int code;
  std::string out;  // stdout only
};
Run run_decant(const std::string& args) {
  const std::string cmd = std::string(DECANT_EXE) + " " + args + " 2>/dev/null";
  FILE* pipe = popen(cmd.c_str(), "r");
  std::string out;
  std::array<char, 4096> buf{};
  while (std::size_t n = fread(buf.data(), 1, buf.size(), pipe)) out.append(buf.data(), n);
  const int status = pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

const std::string kScene = std::string(DECANT_SOURCE_DIR) + "/bench/scenes/iiwa_bottle_glass.json";

TEST(PlanCliScene, InitOnlyWritesTrajectoryAndRecords) {
  const auto dir = std::filesystem::temp_directory_path() / "decant_plan_cli_test";
  std::filesystem::remove_all(dir);
  const Run r = run_decant("--quiet plan " + kScene + " --init-only --out " + dir.string());
  ASSERT_EQ(r.code, 0) << r.out;
  const auto summary = nlohmann::json::parse(r.out);
  EXPECT_TRUE(summary.at("feasible").get<bool>());
  EXPECT_EQ(summary.at("passes").size(), 2u);
  std::ifstream csv(dir / "trajectory.csv");
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header.rfind("time,iiwa_joint_1,", 0), 0u) << header;
  int rows = 0;
  for (std::string line; std::getline(csv, line);) ++rows;
  EXPECT_EQ(rows, 1501);
  std::ifstream sj(dir / "solve.json");
  const auto solve = nlohmann::json::parse(sj);
  ASSERT_EQ(solve.at("passes").size(), 2u);
  const auto& it = solve.at("passes")[0].at("iterations");
  ASSERT_FALSE(it.empty());
  EXPECT_TRUE(it.back().contains("terms"));
  EXPECT_TRUE(it.back().contains("constraints"));
  EXPECT_TRUE(std::filesystem::exists(dir / "trajectory.json"));
  std::filesystem::remove_all(dir);
}

TEST(PlanCli, MissingSceneIsAUsageError) {
  const Run r = run_decant("plan /nonexistent/scene.json --init-only --out /tmp/x");
  EXPECT_EQ(r.code, 2);
}

}  // namespace
