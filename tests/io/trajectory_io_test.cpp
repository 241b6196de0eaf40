#include "io/trajectory_io.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "kernels/error.h"
#include "tests/temp_dir.h"

namespace fs = std::filesystem;
using decant::planner::Trajectory;

TEST(TrajectoryIo, CsvRoundTripIsBitwise) {
  Trajectory t;
  t.dt = 0.01;
  t.joint_names = {"j1", "j2", "j3"};
  t.q.resize(11, 3);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-3, 3);
  for (int i = 0; i < t.q.size(); ++i) t.q.data()[i] = u(rng);
  const decant::test::TempDir tmp("traj");
  const fs::path p = tmp / "t.csv";
  decant::io::write_trajectory_csv(p, t);
  Trajectory r = decant::io::read_trajectory_csv(p);
  EXPECT_EQ(r.joint_names, t.joint_names);
  EXPECT_EQ(r.q, t.q);  // 17 significant digits round-trip doubles exactly
  EXPECT_NEAR(r.dt, t.dt, 1e-15);
}

TEST(TrajectoryIo, BadCsvNamesLineAndColumn) {
  const decant::test::TempDir tmp("traj_bad");
  const fs::path p = tmp / "bad.csv";
  {
    std::ofstream(p) << "time,a\n0,1\n0.01,oops\n";
  }
  try {
    decant::io::read_trajectory_csv(p);
    FAIL();
  } catch (const decant::Error& e) {
    std::string m = e.what();
    EXPECT_NE(m.find(":3:"), std::string::npos) << m;
    EXPECT_NE(m.find("'a'"), std::string::npos) << m;
  }
}

TEST(TrajectoryIo, JsonHasRowsPerStep) {
  Eigen::VectorXd q1(2);
  q1 << 1, 2;
  auto t = Trajectory::constant(q1, 0.02, 0.01, {"x", "y"});
  auto j = decant::io::trajectory_to_json(t);
  ASSERT_EQ(j["q"].size(), 3u);
  EXPECT_EQ(j["q"][2][1].get<double>(), 2.0);
  EXPECT_EQ(j["joint_names"][0], "x");
}
