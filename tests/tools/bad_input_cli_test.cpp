// Bad input through the executable (issue 10): each defect exits non-zero with a message
// naming the file and the field, and leaves no output folder or partial file behind.
// (The messages themselves, one case per defect, are tests/io/bad_input_test.cpp.)
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "run_decant.h"
#include "tests/temp_dir.h"

using decant::test::DecantRun;
using decant::test::run_decant;

namespace fs = std::filesystem;

namespace {

const std::string kData = DECANT_TEST_DATA_DIR;
const std::string kUrdf = kData + "/robots/iiwa14-drake/iiwa14_spheres_collision.urdf";

std::string scene(const std::string& rest) {
  return R"({"robot": {"urdf": ")" + kUrdf + R"(", "end_effector": "iiwa_link_7"},
    "source": {"generated": {"shape": "bottle"}, "fill": {"fraction": 0.5}},
    "target": {"generated": {"shape": "glass"}, "pose": {"xyz": [0.6, -0.3, 0]}})" + rest + "}";
}

struct CliCase {
  const char* name;
  std::string file_name;
  std::string content;
  std::string command;              // "{}" is replaced by the file, "{out}" by the output folder
  std::vector<std::string> expect;  // in stdout + stderr
};

std::vector<CliCase> cli_cases() {
  return {
      {"PlanMalformedJson", "s.json", "{\"time\": {\"dt\": 0.01,}", "plan {} --out {out}",
       {"s.json", "not valid JSON", "line 1, column"}},
      {"PlanInitOnlyWrongType", "s.json", scene(R"(, "time": {"dt": "fast"})"), "plan {} --init-only --out {out}",
       {"s.json", "/time/dt", "expected a time step"}},
      {"PlanNegativeDensity", "s.json", scene(R"(, "liquid": {"density": -1})"), "plan {} --out {out}",
       {"s.json", "/liquid/density", "expected a density > 0"}},
      {"PlanBeyondMemory", "s.json", scene(R"(, "liquid": {"particle_spacing": 0.00002})"), "plan {} --out {out}",
       {"s.json", "/liquid/particle_spacing", "particles: engine", "expected at most the memory budget"}},
      {"PlanBeyondGivenBudget", "s.json", scene(""), "plan {} --memory-budget 1M --out {out}",
       {"s.json", "/liquid/particle_spacing", "memory budget of 1.00 MB (--memory-budget 1M)"}},
      {"SimulateBeyondMemory", "s.json", scene(R"(, "liquid": {"particle_spacing": 0.00002})"),
       "simulate {} --out {out}",
       {"s.json", "/liquid/particle_spacing", "particles: engine", "expected at most the memory budget"}},
      {"SimulateBeyondGivenBudget", "s.json", scene(""), "simulate {} --memory-budget 1M --out {out}",
       {"s.json", "memory budget of 1.00 MB (--memory-budget 1M)"}},
      {"PlanBadBudget", "s.json", scene(""), "plan {} --memory-budget lots --out {out}",
       {"--memory-budget: found 'lots'", "expected a size such as 8G"}},
      {"SceneMalformedUrdf", "r.urdf", "<robot name='x'><link name='a'>", "robot {}",
       {"r.urdf", "not a valid URDF", "expected well-formed XML"}},
      {"ContainerMeshWithoutFaces", "m.obj", "v 0 0 0\nv 1 0 0\n", "container {}",
       {"m.obj", "the mesh has no faces"}},
      {"ContainerBadStl", "m.stl", "not an stl", "container {}", {"m.stl", "not an STL file"}},
  };
}

class BadInputCli : public testing::TestWithParam<CliCase> {};

TEST_P(BadInputCli, ExitsNonZeroNamingTheFieldAndLeavesNoOutput) {
  const CliCase& c = GetParam();
  const decant::test::TempDir tmp(std::string("bad_cli_") + c.name);
  const fs::path& dir = tmp.path();
  const fs::path file = dir / c.file_name, out = dir / "out";
  std::ofstream(file, std::ios::binary) << c.content;
  std::string cmd = c.command;
  cmd.replace(cmd.find("{}"), 2, file.string());
  if (auto p = cmd.find("{out}"); p != std::string::npos) cmd.replace(p, 5, out.string());
  const DecantRun r = run_decant("--quiet " + cmd);
  EXPECT_EQ(r.code, 1) << r.out;
  for (const std::string& s : c.expect) EXPECT_NE(r.out.find(s), std::string::npos) << "no '" << s << "' in:\n" << r.out;
  EXPECT_FALSE(fs::exists(out)) << out << " was created";
  // Nothing else beside the input (no temporaries of atomic writes).
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir)) files += e.path() != file;
  EXPECT_EQ(files, 0);
}

INSTANTIATE_TEST_SUITE_P(Table, BadInputCli, testing::ValuesIn(cli_cases()),
                         [](const testing::TestParamInfo<CliCase>& i) { return std::string(i.param.name); });

}  // namespace
