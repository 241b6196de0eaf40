// kernels/rigid.h: poses, their Eigen-isometry conversions and the velocity of a moving solid.
#include <gtest/gtest.h>

#include <cmath>

#include "kernels/rigid.h"

using decant::kernels::Pose;
using decant::kernels::RigidMotion;

namespace {

Eigen::Isometry3d some_transform() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()) *
                Eigen::AngleAxisd(-1.9, Eigen::Vector3d::UnitZ()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.6, -0.3, 1.25);
  return T;
}

}  // namespace

// The conversions are exact up to the rounding of a quaternion round trip (a few ulps of
// unit-sized entries: 1e-14 leaves room for ~50 of them).
TEST(Rigid, IsometryRoundTripIsTheSameTransform) {
  const Eigen::Isometry3d T = some_transform();
  const Pose p = Pose::from_isometry(T);
  EXPECT_LT((p.isometry().matrix() - T.matrix()).cwiseAbs().maxCoeff(), 1e-14);
  const Eigen::Vector3d x(0.1, 0.2, -0.4);
  EXPECT_LT((p.to_world(x) - T * x).norm(), 1e-14);
  EXPECT_LT((p.to_local(p.to_world(x)) - x).norm(), 1e-14);
}

// A quarter turn about z in 0.5 s is 𝜋 rad/s about +z; a point 1 m out on x moves at 𝜋 m/s
// along +y (v = ω × r). Exact but for the angle–axis extraction's rounding.
TEST(Rigid, MotionVelocityIsOmegaCrossR) {
  RigidMotion m;
  m.dt = 0.5;
  m.end.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  EXPECT_LT((m.angular_velocity() - Eigen::Vector3d(0, 0, M_PI)).norm(), 1e-12);
  EXPECT_LT((m.velocity_at(Eigen::Vector3d(1, 0, 0), m.begin) - Eigen::Vector3d(0, M_PI, 0)).norm(), 1e-12);
  // Half way, the slerped pose has turned by 45 degrees.
  const Pose mid = m.at(0.5);
  EXPECT_LT((mid.to_world(Eigen::Vector3d(1, 0, 0)) - Eigen::Vector3d(M_SQRT1_2, M_SQRT1_2, 0)).norm(), 1e-12);
}
