#include "planner/trajectory.h"

#include <gtest/gtest.h>

#include <cmath>

#include "kernels/error.h"

using decant::planner::Trajectory;

TEST(Trajectory, ConstantHasPaperStepCount) {
  // Paper Table 1: T = 15 s, dt = 0.01 s -> N = T/dt + 1 = 1501 configurations.
  Eigen::VectorXd q1(2);
  q1 << 0.1, -0.2;
  auto t = Trajectory::constant(q1, 15.0, 0.01, {"a", "b"});
  EXPECT_EQ(t.steps(), 1501);
  EXPECT_EQ(t.dofs(), 2);
  EXPECT_DOUBLE_EQ(t.duration(), 15.0);
  EXPECT_EQ(t.q.row(1500), q1.transpose());
}

TEST(Trajectory, RejectsBadInput) {
  Eigen::VectorXd q1(1);
  q1 << 0.0;
  EXPECT_THROW(Trajectory::constant(q1, 1.0, -0.01, {"a"}), decant::Error);
  EXPECT_THROW(Trajectory::constant(q1, 1.0, 0.01, {"a", "b"}), decant::Error);
  auto t = Trajectory::constant(q1, 1.0, 0.5, {"a"});
  t.q(1, 0) = std::nan("");
  try {
    t.validate();
    FAIL() << "NaN accepted";
  } catch (const decant::Error& e) {
    EXPECT_NE(std::string(e.what()).find("step 1"), std::string::npos) << e.what();
  }
}
