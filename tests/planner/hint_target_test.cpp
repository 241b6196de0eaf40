// c_hint's target above the target opening (planner/hint_target.h) on an analytic rim.
#include "planner/hint_target.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>

namespace decant::planner {
namespace {

// Unsigned distance to a horizontal circle (a glass rim): radius R about the z axis, z = 0.
class RimField final : public DistanceField {
 public:
  explicit RimField(double r) : r_(r) {}
  double distance(const Eigen::Vector3d& p, Eigen::Vector3d*) const override {
    return std::hypot(p.head<2>().norm() - r_, p.z());
  }
  double max_distance() const override { return 1e9; }

 private:
  double r_;
};

// A container of one sphere (radius r) on its axis, L behind the opening; target opening
// at the origin, rim radius R = L. Horizontal and over the origin at height h, the sphere
// sits right above the rim: its distance to the rim is h, so the lowest admissible height
// is r + ε + buffer.
PouringProblem one_sphere_container(double rim, double r) {
  PouringProblem p;
  p.field = std::make_shared<RimField>(rim);
  p.target_opening = Eigen::Vector3d::Zero();
  p.robot.base_pose.translation() = Eigen::Vector3d(-0.6, 0.0, 0.0);  // approach along +x
  p.tip_T_container = Eigen::Isometry3d::Identity();
  p.tip_T_container.translation() = Eigen::Vector3d(0.3, 0.1, -0.2);  // any grasp
  p.source_opening = Eigen::Vector3d(0, 0, 0.1);
  CollisionSphere s;
  s.container = true;
  s.radius = r;
  s.centre = p.tip_T_container * Eigen::Vector3d(0, 0, 0.1 - rim);  // tip frame
  p.spheres.spheres.push_back(s);
  CollisionSphere arm;  // an arm sphere far below: ignored (its clearance depends on q)
  arm.centre = Eigen::Vector3d(0, 0, -5);
  arm.radius = 0.05;
  p.spheres.spheres.push_back(arm);
  p.safety_margin = 0.01;
  return p;
}

TEST(HintTarget, LowestHeightThatClearsTheRim) {
  const PouringProblem p = one_sphere_container(0.035, 0.02);
  HintHeightOptions o;
  o.buffer = 0.003;
  o.step = 0.0005;
  const HintHeight h = hint_height_for_clearance(p, o);
  ASSERT_TRUE(h.found) << h.report;
  // Tolerance: one search step (the height is the first step that clears).
  EXPECT_NEAR(h.height, 0.02 + 0.01 + 0.003, o.step + 1e-12) << h.report;
  EXPECT_GE(h.slack, o.buffer);
  PouringProblem q = p;
  q.hint_height = h.height;
  EXPECT_NEAR((q.hint_target() - Eigen::Vector3d(0, 0, h.height)).norm(), 0.0, 1e-15);
}

TEST(HintTarget, NoFieldMeansTheOpeningItself) {
  PouringProblem p = one_sphere_container(0.035, 0.02);
  p.field.reset();
  const HintHeight h = hint_height_for_clearance(p);
  EXPECT_TRUE(h.found);
  EXPECT_EQ(h.height, 0.0);
}

TEST(HintTarget, NothingClearsWithinTheLimit) {
  PouringProblem p = one_sphere_container(0.035, 0.02);
  HintHeightOptions o;
  o.max_height = 0.01;  // below r + ε
  const HintHeight h = hint_height_for_clearance(p, o);
  EXPECT_FALSE(h.found);
  EXPECT_EQ(h.height, 0.0);
  EXPECT_NE(h.report.find("no height"), std::string::npos) << h.report;
}

}  // namespace
}  // namespace decant::planner
