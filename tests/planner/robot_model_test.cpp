// RobotModel on a hand-built arm whose forward kinematics is known in closed form.
#include "planner/robot_model.h"

#include <gtest/gtest.h>

#include <cmath>

#include "kernels/error.h"

using namespace decant::planner;

namespace {

// base -(revolute z at 0)- l1 -(revolute z, origin x=a)- l2 -(prismatic x, origin x=b)- l3
// -(fixed, origin x=c)- tip;  plus a revolute "finger" off l2 (not on the chain).
RobotModel planar_arm(double a, double b, double c) {
  RobotModel m;
  m.name = "planar";
  for (const char* n : {"base", "l1", "l2", "l3", "tip", "finger"}) m.links.push_back({n, -1, {}});
  auto add = [&](const char* n, JointType t, int parent, int child, Eigen::Vector3d xyz,
                 Eigen::Vector3d axis) {
    Joint j;
    j.name = n;
    j.type = t;
    j.parent_link = parent;
    j.child_link = child;
    j.origin.translation() = xyz;
    j.axis = axis;
    m.links[child].parent_joint = static_cast<int>(m.joints.size());
    m.joints.push_back(j);
  };
  add("j1", JointType::Revolute, 0, 1, {0, 0, 0}, Eigen::Vector3d::UnitZ());
  add("j2", JointType::Continuous, 1, 2, {a, 0, 0}, Eigen::Vector3d::UnitZ());
  add("j3", JointType::Prismatic, 2, 3, {b, 0, 0}, Eigen::Vector3d::UnitX());
  add("jt", JointType::Fixed, 3, 4, {c, 0, 0}, Eigen::Vector3d::UnitZ());
  add("jf", JointType::Revolute, 2, 5, {0, 0, 0.1}, Eigen::Vector3d::UnitY());
  m.set_tip("tip");
  return m;
}

}  // namespace

TEST(RobotModel, ChainAndDofs) {
  RobotModel m = planar_arm(0.3, 0.2, 0.1);
  ASSERT_EQ(m.dofs(), 3);
  EXPECT_EQ(m.dof_names(), (std::vector<std::string>{"j1", "j2", "j3"}));
  EXPECT_EQ(m.joints[m.joint_index("jf")].dof, -1);
  EXPECT_EQ(m.tip_link, m.link_index("tip"));
  m.set_tip("l2");
  EXPECT_EQ(m.dofs(), 2);
  EXPECT_EQ(m.joints[m.joint_index("j3")].dof, -1);
}

TEST(RobotModel, UnknownNamesAndBadSizesThrowWithTheName) {
  RobotModel m = planar_arm(0.3, 0.2, 0.1);
  try {
    m.set_tip("nope");
    FAIL() << "no throw";
  } catch (const decant::Error& e) {
    EXPECT_NE(std::string(e.what()).find("nope"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("finger"), std::string::npos) << e.what();
  }
  EXPECT_THROW(m.set_tip("base"), decant::Error);  // no movable joint above the root
  RobotData d(m);
  EXPECT_THROW(forward_kinematics(m, d, Eigen::VectorXd::Zero(2)), decant::Error);
}

// Closed form: tip = R(q1) [a,0,0] + R(q1+q2) [b + q3 + c, 0, 0]. Tolerance 1e-12: a few
// double roundings of O(1) quantities.
TEST(RobotModel, ForwardKinematicsMatchesClosedForm) {
  const double a = 0.3, b = 0.2, c = 0.1;
  RobotModel m = planar_arm(a, b, c);
  m.base_pose.translation() = Eigen::Vector3d(1, 2, 3);
  RobotData d(m);
  for (double q1 : {-1.0, 0.3, 2.5})
    for (double q2 : {-2.0, 0.7})
      for (double q3 : {0.0, 0.05}) {
        forward_kinematics(m, d, Eigen::Vector3d(q1, q2, q3));
        const Eigen::Vector3d want =
            Eigen::Vector3d(1, 2, 3) + a * Eigen::Vector3d(std::cos(q1), std::sin(q1), 0) +
            (b + q3 + c) * Eigen::Vector3d(std::cos(q1 + q2), std::sin(q1 + q2), 0);
        EXPECT_LT((d.link_pose[m.tip_link].translation() - want).norm(), 1e-12);
        const Eigen::Matrix3d R = d.link_pose[m.tip_link].linear();
        EXPECT_NEAR(std::atan2(R(1, 0), R(0, 0)), std::remainder(q1 + q2, 2 * M_PI), 1e-12);
      }
}

// Analytic Jacobians against central differences, h = 1e-6: truncation O(h²) ≈ 1e-12,
// roundoff ≈ 1e-16/h = 1e-10, so 1e-8 has margin.
TEST(RobotModel, JacobiansMatchCentralDifferences) {
  RobotModel m = planar_arm(0.3, 0.2, 0.1);
  RobotData d(m), dp(m), dm(m);
  const Eigen::Vector3d q(0.4, -0.9, 0.03), local(0.01, -0.02, 0.05);
  forward_kinematics(m, d, q);
  const Eigen::Vector3d p = d.link_pose[m.tip_link] * local;
  Eigen::Matrix3Xd J(3, 3), W(3, 3);
  point_jacobian(m, d, m.tip_link, p, J);
  angular_jacobian(m, d, m.tip_link, W);
  const double h = 1e-6;
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d e = Eigen::Vector3d::Zero();
    e[k] = h;
    forward_kinematics(m, dp, q + e);
    forward_kinematics(m, dm, q - e);
    const Eigen::Vector3d fd = (dp.link_pose[m.tip_link] * local - dm.link_pose[m.tip_link] * local) / (2 * h);
    EXPECT_LT((fd - J.col(k)).norm(), 1e-8) << "dof " << k;
    const Eigen::Matrix3d dR =
        (dp.link_pose[m.tip_link].linear() - dm.link_pose[m.tip_link].linear()) / (2 * h);
    for (int c = 0; c < 3; ++c) {
      const Eigen::Vector3d v = d.link_pose[m.tip_link].linear().col(c);
      EXPECT_LT((dR.col(c) - W.col(k).cross(v)).norm(), 1e-8) << "dof " << k;
    }
  }
  // A link above part of the chain: columns of joints below it are zero.
  point_jacobian(m, d, m.link_index("l1"), p, J);
  EXPECT_EQ(J.col(1).norm() + J.col(2).norm(), 0.0);
}
