// `decant simulate SCENE [--trajectory CSV] --out DIR [--every K]` on the small test scene
// (tests/data/scenes/small_pour.json): frames, summary, and the errors a bad trajectory gets.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "io/vdb_frames.h"

#include "run_decant.h"
#include "tests/temp_dir.h"

using decant::test::DecantRun;

namespace fs = std::filesystem;

namespace {

// stderr captured apart from stdout
DecantRun run_decant(const std::string& args) {
  return decant::test::run_decant(args, decant::test::StderrTo::separate);
}

const std::string kScene = std::string(DECANT_TEST_DATA_DIR) + "/scenes/small_pour.json";
const char* kJoints = "iiwa_joint_1,iiwa_joint_2,iiwa_joint_3,iiwa_joint_4,iiwa_joint_5,iiwa_joint_6,iiwa_joint_7";
const char* kStart = "-0.073107,1.254208,0.498040,-0.921704,0.780916,1.994395,1.020278";  // the scene's q_1

// A CSV of `rows` rows `dt` apart, every row q_1, with the given header.
fs::path write_csv(const fs::path& dir, const std::string& header, int rows, double dt) {
  fs::create_directories(dir);
  const fs::path p = dir / "q.csv";
  std::ofstream f(p);
  f << header << "\n";
  for (int i = 0; i < rows; ++i) f << i * dt << "," << kStart << "\n";
  return p;
}

}  // namespace

TEST(SimulateCli, MissingOutIsAUsageError) {
  EXPECT_EQ(run_decant("simulate " + kScene).code, 2);
  EXPECT_EQ(run_decant("simulate /nonexistent.json --out /tmp/x").code, 2);
  EXPECT_EQ(run_decant("simulate " + kScene + " --out /tmp/x --steps 3 --duration 0.03").code, 2);  // exclusive
  EXPECT_EQ(run_decant("simulate " + kScene + " --out /tmp/x --every 0").code, 2);
}

// Bad trajectories are refused before anything is simulated, naming the file and the rule.
TEST(SimulateCliScene, BadTrajectoryIsRefusedWithTheReason) {
  const decant::test::TempDir tmp("simulate_cli_bad");
  const fs::path& dir = tmp.path();
  {
    const fs::path csv = write_csv(dir, std::string("time,a,b,c,d,e,f,g"), 121, 0.01);
    const DecantRun r = run_decant("--quiet simulate " + kScene + " --trajectory " + csv.string() + " --out " + (dir / "o").string());
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.err.find(csv.string()), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("chain order (iiwa_joint_1,"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("found a,b,c"), std::string::npos) << r.err;
  }
  {
    const fs::path csv = write_csv(dir, std::string("time,") + kJoints, 121, 0.02);
    const DecantRun r = run_decant("--quiet simulate " + kScene + " --trajectory " + csv.string() + " --out " + (dir / "o").string());
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.err.find("0.02 s apart; expected the scene's /time/dt = 0.01 s"), std::string::npos) << r.err;
  }
  {
    const fs::path csv = write_csv(dir, std::string("time,") + kJoints, 50, 0.01);
    const DecantRun r = run_decant("--quiet simulate " + kScene + " --trajectory " + csv.string() + " --out " + (dir / "o").string());
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.err.find("50 rows; expected the scene's N"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("= 121"), std::string::npos) << r.err;
    // A prefix is fine with --steps, unless it is longer than the file.
    const DecantRun longer = run_decant("--quiet simulate " + kScene + " --trajectory " + csv.string() + " --steps 60 --out " +
                                  (dir / "o").string());
    EXPECT_EQ(longer.code, 1);
    EXPECT_NE(longer.err.find("50 rows; 60 steps need 61"), std::string::npos) << longer.err;
  }
  EXPECT_FALSE(fs::exists(dir / "o" / "simulate.json"));
}

// A short pass along a CSV (q_1 held, written as a file): frames at 0, every K and the last,
// readable, with stable ids; the summary's fractions sum to 1.
TEST(SimulateCliScene, WritesFramesAndSummary) {
  const decant::test::TempDir tmp("simulate_cli_frames");
  const fs::path& dir = tmp.path();
  const fs::path csv = write_csv(dir, std::string("time,") + kJoints, 121, 0.01);
  const DecantRun r = run_decant("--threads 1 --quiet simulate " + kScene + " --trajectory " + csv.string() +
                           " --steps 5 --every 2 --surface --out " + (dir / "o").string());
  ASSERT_EQ(r.code, 0) << r.err;
  const auto summary = nlohmann::json::parse(r.out);
  EXPECT_EQ(summary.at("schema"), "decant.simulate/1");
  EXPECT_EQ(summary.at("steps"), 5);
  EXPECT_EQ(summary.at("threads"), 1);
  EXPECT_EQ(summary.at("frames").at("count"), 4);  // 0, 2, 4 and the last, 5
  const auto& o = summary.at("outcome");
  // Fractions of one particle count: they sum to 1 up to rounding (1e-12).
  EXPECT_NEAR(o.at("in_target").get<double>() + o.at("in_source").get<double>() + o.at("spilled").get<double>(), 1.0,
              1e-12);
  // Held still in the glass for 0.05 s, all the liquid is still in the source.
  EXPECT_EQ(o.at("in_source").get<double>(), 1.0);
  // Fault counts (issue 10) over the 5 steps: the object is there with every field, and
  // liquid held still in a glass has no NaN and nothing outside the domain walls.
  const auto& faults = summary.at("faults");
  EXPECT_EQ(faults.at("steps"), 5);
  EXPECT_EQ(faults.at("non_finite"), 0);
  EXPECT_EQ(faults.at("escaped_particles"), 0);
  EXPECT_EQ(faults.at("first_escape_step"), -1);
  for (const char* key : {"pressure_unconverged", "pressure_unconverged_steps", "cfl_overruns", "max_cfl"})
    EXPECT_TRUE(faults.at(key).is_number()) << key;
  std::ifstream sj(dir / "o" / "simulate.json");
  EXPECT_EQ(nlohmann::json::parse(sj), summary);  // the file is the summary
  const std::size_t n = summary.at("particles").get<std::size_t>();
  for (int step : {0, 2, 4, 5}) {
    const decant::io::Frame f = decant::io::read_frame(decant::io::frame_path(dir / "o", step), {});
    EXPECT_EQ(f.step, step);
    EXPECT_NEAR(f.time, 0.01 * step, 1e-12);
    ASSERT_EQ(f.position.size(), n);
    for (std::size_t j = 0; j < n; ++j) ASSERT_EQ(f.id[j], static_cast<std::int64_t>(j));
    EXPECT_TRUE(f.has_surface);
    EXPECT_EQ(f.solid_names.size(), 3u);  // the glass, the tank, the table
  }
  EXPECT_FALSE(fs::exists(decant::io::frame_path(dir / "o", 1)));
}
