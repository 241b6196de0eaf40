// Scene tests of issue 6 on the real iiwa14: the two-pass initialization Q_C1, Q_C2.
// (Hand-built problem in tests/io/iiwa_problem.h until the bundled scene is wired.)
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <optional>

#include "io/scene_to_problem.h"
#include "planner/initialization.h"
#include "tests/io/iiwa_problem.h"

namespace decant {
namespace {

using planner::InitializationResult;
using planner::PouringProblem;

// Checks a trajectory against the issue's requirements with FK of its own (not the
// optimizer's constraint code); returns the minimum clearance (m) beyond ε found. Spheres
// on links that no joint moves (the base) are the scene's business and are skipped.
double expect_feasible(const PouringProblem& p, const planner::Trajectory& t) {
  EXPECT_EQ(t.steps(), p.steps());
  EXPECT_EQ(t.q.row(0), p.q1.transpose()) << "must start at q_1";
  planner::RobotData data(p.robot);
  std::vector<bool> moves;
  for (const auto& s : p.spheres.spheres) {
    bool m = false;
    for (int l = s.link; p.robot.links[l].parent_joint >= 0;) {
      const auto& j = p.robot.joints[p.robot.links[l].parent_joint];
      m = m || j.dof >= 0;
      l = j.parent_link;
    }
    moves.push_back(m);
  }
  double min_slack = 1e9;
  int bad = 0;
  for (int i = 0; i < t.steps(); ++i) {
    for (int j = 0; j < t.dofs(); ++j) {
      bad += t.q(i, j) < p.lower[j] || t.q(i, j) > p.upper[j];
      if (i > 0) bad += std::abs(t.q(i, j) - t.q(i - 1, j)) / p.dt > p.velocity[j] * (1 + 1e-9);
    }
    planner::forward_kinematics(p.robot, data, t.q.row(i).transpose());
    std::vector<Eigen::Vector3d> x;
    for (const auto& s : p.spheres.spheres) x.push_back(data.link_pose[s.link] * s.centre);
    for (std::size_t k = 0; k < x.size(); ++k) {
      if (!moves[k]) continue;  // on a link no joint moves (the base): the scene's clearance
      const double slack = p.field->distance(x[k]) - p.spheres.spheres[k].radius - p.safety_margin;
      min_slack = std::min(min_slack, slack);
      bad += slack < 0;
    }
    for (const auto& [a, b] : p.spheres.self_pairs) {
      const double slack = (x[a] - x[b]).norm() - p.spheres.spheres[a].radius -
                           p.spheres.spheres[b].radius - p.safety_margin;
      min_slack = std::min(min_slack, slack);
      bad += slack < 0;
    }
  }
  EXPECT_EQ(bad, 0) << "limit or clearance violations";
  return min_slack;
}

// One initialization per suite, shared by its tests (it takes seconds): the problem comes
// from `Make`.
template <PouringProblem (*Make)()>
class InitializedScene : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    problem_ = std::make_unique<PouringProblem>(Make());
    result_ = std::make_unique<InitializationResult>(planner::initialize(*problem_));
  }
  static void TearDownTestSuite() {
    result_.reset();
    problem_.reset();
  }
  static inline std::unique_ptr<PouringProblem> problem_;
  static inline std::unique_ptr<InitializationResult> result_;
};

using IiwaBottleGlassScene = InitializedScene<&testing::iiwa_bottle_glass_problem>;

TEST_F(IiwaBottleGlassScene, ProblemIsTheIssuesSize) {
  EXPECT_EQ(problem_->steps(), 1501);
  EXPECT_EQ(problem_->dofs(), 7);
  EXPECT_EQ(problem_->phase_steps(), 600);
}

TEST_F(IiwaBottleGlassScene, InitializationIsFeasible) {
  const InitializationResult& r = *result_;
  EXPECT_TRUE(r.feasible) << r.infeasible;
  std::cout << "pass1: " << r.pass1.evaluations << " evaluations, " << r.pass1.seconds
            << " s, status " << r.pass1.status << "; pass2: " << r.pass2.evaluations
            << " evaluations, " << r.pass2.seconds << " s, status " << r.pass2.status
            << "; total " << r.seconds << " s\n";
}

TEST_F(IiwaBottleGlassScene, Pass1BringsTheOpeningToTheTarget) {
  EXPECT_LT(result_->pass1_end.opening_distance, 0.01);
  std::cout << "pass 1: opening centre " << result_->pass1_end.opening_distance * 1000
            << " mm from the target at P\n";
}

TEST_F(IiwaBottleGlassScene, Pass2AxisIsHorizontalAtP) {
  ASSERT_TRUE(result_->pass2_run) << result_->infeasible;
  EXPECT_LT(result_->pass2_end.axis_tilt_deg, 5.0);
  std::cout << "pass 2: container axis " << result_->pass2_end.axis_tilt_deg
            << " deg from horizontal at P, opening " << result_->pass2_end.opening_distance * 1000
            << " mm from the target\n";
}

TEST_F(IiwaBottleGlassScene, QC2StartsAtQ1WithinLimitsAndClear) {
  ASSERT_TRUE(result_->pass2_run) << result_->infeasible;
  const double slack1 = expect_feasible(*problem_, result_->q_c1);
  const double slack2 = expect_feasible(*problem_, result_->q_c2);
  std::cout << "min clearance beyond eps: Q_C1 " << slack1 * 1000 << " mm, Q_C2 "
            << slack2 * 1000 << " mm\n";
}

TEST(IiwaBottleGlassSceneReport, OutOfReachTargetIsInfeasible) {
  PouringProblem p = testing::iiwa_bottle_glass_problem();
  p.target_opening = Eigen::Vector3d(2.0, -0.3, 0.5);  // the iiwa14 reaches ~0.82 m
  p.solver.max_outer_iterations = 4;
  const InitializationResult r = planner::initialize(p);
  EXPECT_FALSE(r.feasible);
  EXPECT_NE(r.infeasible.find("infeasible"), std::string::npos) << r.infeasible;
  EXPECT_NE(r.infeasible.find("out of reach"), std::string::npos) << r.infeasible;
  std::cout << r.infeasible << "\n";
}

// --- the bundled scene ------------------------------------------------------------------------
// bench/scenes/iiwa_bottle_glass.json through io::load_pouring_problem: the VDB distance
// field of the table and the glass, fitted container spheres, the generated bottle's opening.
PouringProblem bundled_bottle_glass_problem() {
  return io::load_pouring_problem(std::string(DECANT_SOURCE_DIR) + "/bench/scenes/iiwa_bottle_glass.json");
}
using BundledIiwaBottleGlassScene = InitializedScene<&bundled_bottle_glass_problem>;

TEST_F(BundledIiwaBottleGlassScene, ProblemFromTheScene) {
  EXPECT_EQ(problem_->steps(), 1501);
  EXPECT_EQ(problem_->dofs(), 7);
  EXPECT_EQ(problem_->phase_steps(), 600);
  EXPECT_NE(problem_->field, nullptr);
  EXPECT_GT(problem_->spheres.spheres.size(), 12u);
  EXPECT_FALSE(problem_->spheres.self_pairs.empty());
}

// Pass 1 on the bundled scene keeps every limit and clearance, and says why it stops.
TEST_F(BundledIiwaBottleGlassScene, Pass1WithinLimitsAndClear) {
  const InitializationResult& r = *result_;
  const double slack = expect_feasible(*problem_, r.q_c1);
  EXPECT_TRUE(r.pass1.feasible) << r.pass1.infeasible;
  if (!r.feasible) {
    EXPECT_NE(r.infeasible.find("infeasible"), std::string::npos);
  }
  std::cout << "bundled scene: " << problem_->spheres.spheres.size() << " spheres, "
            << problem_->spheres.self_pairs.size() << " pairs; pass1 " << r.pass1.evaluations
            << " evaluations " << r.pass1.seconds << " s, reach "
            << r.pass1_end.opening_distance * 1000 << " mm, min clearance beyond eps "
            << slack * 1000 << " mm; " << (r.feasible ? "feasible" : r.infeasible) << "\n";
}

// The issue's requirements on this scene. Pass 1 must bring the source opening "within
// 1 cm of the target's": c_hint's target is the glass's opening centre raised to the lowest
// height at which the horizontal bottle keeps ε + 3 mm from the glass (planner/hint_target.h:
// the rim-plane centre itself is out of reach under hard clearances), so the 1 cm is checked
// both against that point and, horizontally, against the opening centre itself (the
// stream's aim); the height above the rim plane is printed. Tolerances: the issue's 1 cm and
// 5°; clearance and limits exact (expect_feasible, 1e-9 relative on velocities).
TEST_F(BundledIiwaBottleGlassScene, TwoPassInitialization) {
  const InitializationResult& r = *result_;
  const PouringProblem& p = *problem_;
  // The height is set by the fitted neck sphere (r ≈ 31 mm) + ε (10 mm) + 3 mm over the
  // rim: a few centimetres, and it must exist.
  EXPECT_GT(p.hint_height, 0.0);
  EXPECT_LT(p.hint_height, 0.10);
  EXPECT_TRUE(r.feasible) << r.infeasible;
  EXPECT_TRUE(r.reach_warning.empty()) << r.reach_warning;
  EXPECT_LT(r.pass1_end.hint_distance, 0.01) << r.infeasible;
  EXPECT_LT(r.pass1_end.horizontal_offset, 0.01) << r.infeasible;
  ASSERT_TRUE(r.pass2_run) << r.infeasible;
  // The axis at P: the scene's pour_tilt (c_orient, energies/tilt.h), within the issue's
  // 5°; axis_tilt_deg is the angle from the horizontal plane.
  const double want = std::abs(p.pour_tilt * 180.0 / M_PI - 90.0);
  EXPECT_NEAR(r.pass1_end.axis_tilt_deg, want, 5.0);
  EXPECT_NEAR(r.pass2_end.axis_tilt_deg, want, 5.0);
  const double slack1 = expect_feasible(p, r.q_c1);
  const double slack2 = expect_feasible(p, r.q_c2);
  std::cout << "bundled scene: hint target " << p.hint_height * 1000
            << " mm above the glass's opening centre; pass 1: " << r.pass1.evaluations
            << " evaluations " << r.pass1.seconds << " s, opening " << r.pass1_end.hint_distance * 1000
            << " mm from the hint target (" << r.pass1_end.horizontal_offset * 1000
            << " mm off the glass's axis, " << r.pass1_end.height * 1000
            << " mm above its rim plane), " << r.pass1.status << "; pass 2: " << r.pass2.evaluations
            << " evaluations " << r.pass2.seconds << " s, " << r.pass2.status << ", tilt at P " << r.pass2_end.axis_tilt_deg
            << " deg, opening " << r.pass2_end.hint_distance * 1000
            << " mm from the hint target; min clearance beyond eps Q_C1 " << slack1 * 1000
            << " mm, Q_C2 " << slack2 * 1000 << " mm\n";
}

}  // namespace
}  // namespace decant
