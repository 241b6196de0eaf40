// The optimizer and the two-pass initialization on the toy arm (toy_problem.h).
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <string>

#include "kernels/error.h"
#include "planner/initialization.h"
#include "planner/optimizer.h"
#include "tests/planner/toy_problem.h"

namespace decant::planner {
namespace {

PouringProblem reachable_toy() {
  PouringProblem p = testing::toy_problem(1.0, 0.01, 0.6);  // N = 101, P = 60
  p.field = std::make_shared<testing::PlaneField>(0.0);       // the floor
  return p;
}

void expect_within_limits(const PouringProblem& p, const Trajectory& t) {
  ASSERT_EQ(t.steps(), p.steps());
  EXPECT_EQ(t.q.row(0), p.q1.transpose());
  for (int i = 0; i < t.steps(); ++i)
    for (int j = 0; j < t.dofs(); ++j) {
      EXPECT_GE(t.q(i, j), p.lower[j]);
      EXPECT_LE(t.q(i, j), p.upper[j]);
      if (i > 0) {
        EXPECT_LE(std::abs(t.q(i, j) - t.q(i - 1, j)) / p.dt, p.velocity[j] * (1 + 1e-9));
      }
    }
}

class ToyInitialization : public ::testing::TestWithParam<Parameterization> {};

TEST_P(ToyInitialization, ReachesTheTargetWithinLimits) {
  PouringProblem p = reachable_toy();
  p.solver.parameterization = GetParam();
  if (GetParam() == Parameterization::Positions) {
    // Positions need a far larger budget than the defaults (optimizer.h explains why).
    p.solver.inner_max_evaluations = 400;
    p.solver.inner_ftol_rel = 1e-8;
    p.solver.ftol_rel = 1e-5;
    p.solver.xtol_rel = 1e-5;
  }
  const InitializationResult r = initialize(p);
  EXPECT_TRUE(r.feasible) << r.infeasible;
  EXPECT_LT(r.pass1_end.opening_distance, 0.01);
  ASSERT_TRUE(r.pass2_run);
  // With positions as variables L-BFGS converges slowly (optimizer.h): only feasibility
  // and the reach are required of it.
  if (GetParam() == Parameterization::Increments) {
    EXPECT_LT(r.pass2_end.axis_tilt_deg, 5.0);
  }
  expect_within_limits(p, r.q_c1);
  expect_within_limits(p, r.q_c2);
  for (const auto& f : r.pass2.families) EXPECT_LE(f.worst.amount, 1e-9) << f.name;
  // Records: outer iterations with the terms and the NLopt families.
  ASSERT_FALSE(r.pass1.iterations.empty());
  const IterationRecord& last = r.pass1.iterations.back();
  EXPECT_EQ(last.terms.size(), 6u);
  EXPECT_EQ(last.constraint_names.size(), 3u);  // limits, clearance_static, clearance_self
  EXPECT_EQ(last.multipliers.size(), 3u);
  EXPECT_GT(r.pass1.evaluations, 0);
}

INSTANTIATE_TEST_SUITE_P(Both, ToyInitialization,
                         ::testing::Values(Parameterization::Increments,
                                           Parameterization::Positions));

TEST(ToyInitializationReport, OutOfReachTargetIsInfeasible) {
  PouringProblem p = reachable_toy();
  p.target_opening = Eigen::Vector3d(3.0, 0.0, 0.5);  // the arm reaches ~1.2 m
  const InitializationResult r = initialize(p);
  EXPECT_FALSE(r.feasible);
  EXPECT_FALSE(r.pass2_run);
  EXPECT_NE(r.infeasible.find("infeasible"), std::string::npos) << r.infeasible;
  EXPECT_NE(r.infeasible.find("out of reach"), std::string::npos) << r.infeasible;
  EXPECT_GT(r.pass1_end.opening_distance, 1.0);
  // It moved as far as it could: from 2.47 m at q_1 to the stretched arm's ≈ 2.15 m.
  EXPECT_LT(r.pass1_end.opening_distance, 2.2) << r.pass1.status;
  std::cout << r.infeasible << "\n" << r.pass1.status << ", " << r.pass1.evaluations
            << " evaluations, " << r.pass1.iterations.size() << " outer records\n";
  expect_within_limits(p, r.q_c1);  // the limits still hold
}

TEST(ToyInitializationReport, StartInCollisionNamesStepZero) {
  PouringProblem p = reachable_toy();
  p.field = std::make_shared<testing::PlaneField>(0.45);  // through link 2's sphere at q_1
  p.solver.max_outer_iterations = 3;
  const InitializationResult r = initialize(p);
  EXPECT_FALSE(r.feasible);
  EXPECT_NE(r.infeasible.find("clearance_static"), std::string::npos) << r.infeasible;
  EXPECT_NE(r.infeasible.find("step 0"), std::string::npos) << r.infeasible;
  EXPECT_EQ(r.pass1.status, "start_infeasible");
}

// What solve() reports when its result is infeasible, on a trajectory that bends joint 2
// into the floor on rows 30..40 (from q_1 in one step and back: too fast as well). A solve
// from a feasible q_1 practically never ends infeasible (AUGLAG keeps its best feasible
// point and q_1 held still is feasible), so the report is checked on the trajectory itself
// through the same check()/describe() that solve() uses.
TEST(ToyInitializationReport, InfeasibleTrajectoryNamesConstraintAndStep) {
  PouringProblem p = reachable_toy();
  TrajectoryOptimizer opt(p);
  Eigen::MatrixXd q = p.q1.transpose().replicate(p.steps(), 1);
  auto lowest = [&](int row) {
    double z = 1e9;
    for (int k = 0; k < opt.kinematics().spheres(); ++k)
      if (opt.kinematics().sphere_moves(k))
        z = std::min(z, opt.kinematics().centre(row, k).z() - p.spheres.spheres[k].radius);
    return z;
  };
  double z0 = 0, zb = 1e9, bend = 0;
  for (double b : {0.8, -0.8}) {
    Eigen::MatrixXd t = q;
    for (int i = 30; i <= 40; ++i) t(i, 1) += b;
    opt.kinematics().compute(t);
    z0 = lowest(0);
    if (lowest(35) < zb) zb = lowest(35), bend = b;
  }
  for (int i = 30; i <= 40; ++i) q(i, 1) += bend;
  ASSERT_GT(z0 - zb, 0.05);  // the bend lowers the arm by centimetres
  // The floor 0.75 (z0 − zb) below q_1's lowest sphere: q_1 clear by more than ε, the bend
  // through it.
  p.field = std::make_shared<testing::PlaneField>(z0 - 0.75 * (z0 - zb));
  TrajectoryOptimizer checker(p);
  bool saw_clearance = false, saw_velocity = false;
  for (const FamilyReport& f : checker.check(q)) {
    const std::string text = describe(f, p.dt);
    std::cout << text << "\n";
    if (f.name == "clearance_static") {
      saw_clearance = true;
      EXPECT_GT(f.worst.amount, 0.0) << text;
      EXPECT_GE(f.worst.step, 30) << text;
      EXPECT_LE(f.worst.step, 40) << text;
      EXPECT_NE(text.find("violates"), std::string::npos) << text;
      EXPECT_NE(text.find("sphere"), std::string::npos) << text;
      EXPECT_NE(text.find("at step " + std::to_string(f.worst.step)), std::string::npos) << text;
    }
    if (f.name == "velocity") {
      saw_velocity = true;
      EXPECT_TRUE(f.worst.step == 30 || f.worst.step == 41) << text;
      EXPECT_NE(text.find("joint '" + p.robot.dof_names()[1] + "'"), std::string::npos) << text;
    }
  }
  EXPECT_TRUE(saw_clearance);
  EXPECT_TRUE(saw_velocity);
}

TEST(Optimizer, RejectsStartNotAtQ1) {
  PouringProblem p = reachable_toy();
  TrajectoryOptimizer opt(p);
  Trajectory t = Trajectory::constant(p.q1, p.duration, p.dt, p.robot.dof_names());
  t.q(0, 1) += 0.1;
  EXPECT_THROW(opt.solve(t, "x"), Error);
}

}  // namespace
}  // namespace decant::planner
