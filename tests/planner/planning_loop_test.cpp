// The planning loop's simulation pass (planner/planning_loop.h) on a hand-built scene: a
// one-joint arm tilts a cup of water over a wide tank.
#include "planner/planning_loop.h"

#include <gtest/gtest.h>

#include <cmath>

#include "kernels/seed.h"
#include "planner/energies/guidance.h"

using namespace decant;
using namespace decant::planner;

namespace {

constexpr double kH = 0.01;                       // voxel (m)
constexpr double kR = 0.04, kHt = 0.08, kT = 0.02;  // cup: inner radius, height, walls (2 voxels)

// One revolute joint about x at (0, 0, 0.5); the container frame is the tip's frame.
RobotModel tilting_arm() {
  RobotModel m;
  m.name = "tilter";
  m.links = {{"base", -1, {}}, {"tip", 0, {}}};
  Joint j;
  j.name = "tilt";
  j.type = JointType::Revolute;
  j.parent_link = 0;
  j.child_link = 1;
  j.origin.translation() = Eigen::Vector3d(0, 0, 0.5);
  j.axis = Eigen::Vector3d::UnitX();
  j.lower = -3;
  j.upper = 3;
  j.velocity = 10;
  m.joints = {j};
  m.set_tip("tip");
  return m;
}

struct World {
  PouringProblem problem;
  LiquidSetup liquid;
};

World make_world() {
  World w;
  w.problem.robot = tilting_arm();
  w.problem.duration = 1.5;
  w.problem.dt = 0.01;
  w.problem.phase1_duration = 0.8;
  w.problem.q1 = Eigen::VectorXd::Zero(1);
  w.problem.target_opening = Eigen::Vector3d(0, -0.25, 0.1);
  w.problem.fill_limits_from_robot();

  auto model = std::make_shared<engine::FluidModel>();
  model->voxel_size = kH;
  model->step_dt = 0.01;
  model->domain = Eigen::AlignedBox3d(Eigen::Vector3d(-0.5, -0.6, -0.05), Eigen::Vector3d(0.5, 0.4, 1.0));
  engine::SolidModel cup;
  cup.name = "cup";
  cup.level_set = kernels::LevelSet::from_function(
      [](const Eigen::Vector3d& x) { return kernels::sdf::cup(x, kR, kHt, kT); },
      Eigen::Vector3d(-kR - kT, -kR - kT, -kT), Eigen::Vector3d(kR + kT, kR + kT, kHt + kT), kH / 2);
  model->solids.push_back(cup);
  engine::SolidModel tank;
  tank.name = "tank";
  const double tr = 0.15, tht = 0.1;
  tank.level_set = kernels::LevelSet::from_function(
      [&](const Eigen::Vector3d& x) { return kernels::sdf::cup(x, tr, tht, kT); },
      Eigen::Vector3d(-tr - kT, -tr - kT, -kT), Eigen::Vector3d(tr + kT, tr + kT, tht + kT), kH / 2);
  tank.poses = {kernels::Pose{Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, -0.25, 0.0)}};
  model->solids.push_back(tank);
  w.liquid.model = model;
  w.liquid.source_solid = 0;
  w.liquid.particles = kernels::seed_particles(
      [](const Eigen::Vector3d& x) { return kernels::sdf::cup_cavity(x, kR, 0.05); },
      Eigen::AlignedBox3d(Eigen::Vector3d(-kR, -kR, 0), Eigen::Vector3d(kR, kR, 0.05)), kH);
  w.liquid.source_cavity = kernels::LevelSet::from_function(
      [](const Eigen::Vector3d& x) { return kernels::sdf::cup_cavity(x, kR, kHt); },
      Eigen::Vector3d(-kR - kT, -kR - kT, -kT), Eigen::Vector3d(kR + kT, kR + kT, kHt + kT), kH / 2);
  w.liquid.target_cavity = kernels::LevelSet::from_function(
      [&](const Eigen::Vector3d& x) { return kernels::sdf::cup_cavity(x, tr, tht); },
      Eigen::Vector3d(-tr - kT, -tr - kT, -kT), Eigen::Vector3d(tr + kT, tr + kT, tht + kT), kH / 2);
  w.liquid.target_pose = tank.poses[0];
  return w;
}

// Tilts to `angle` (rad) over the first 0.8 s, then holds.
Trajectory tilt(const PouringProblem& p, double angle) {
  Trajectory t = Trajectory::constant(p.q1, p.duration, p.dt, p.robot.dof_names());
  for (int i = 0; i < t.steps(); ++i) t.q(i, 0) = angle * std::min(1.0, i * p.dt / 0.8);
  return t;
}

}  // namespace

TEST(PlanningLoop, ContainerPosesAreForwardKinematics) {
  World w = make_world();
  Trajectory q = tilt(w.problem, 1.0);
  auto poses = container_poses(w.problem, q);
  ASSERT_EQ(poses.size(), static_cast<std::size_t>(q.steps()));
  for (int i = 0; i < q.steps(); i += 17) {
    // T_Od(q) = Translation(0, 0, 0.5) · Rx(q): exact up to rounding (1e-12).
    const Eigen::Quaterniond r(Eigen::AngleAxisd(q.q(i, 0), Eigen::Vector3d::UnitX()));
    EXPECT_LT(poses[i].rotation.angularDistance(r), 1e-12);
    EXPECT_LT((poses[i].translation - Eigen::Vector3d(0, 0, 0.5)).norm(), 1e-12);
  }
}

TEST(PlanningLoop, TrajectoryDistanceIsRmsOverRows) {
  World w = make_world();
  Trajectory a = tilt(w.problem, 1.0), b = a;
  b.q.array() += 0.25;
  EXPECT_NEAR(trajectory_distance(a, b), 0.25, 1e-15);
  EXPECT_EQ(trajectory_distance(a, a), 0.0);
}

// The final choice: the most liquid in the target among simulated iterations with a
// feasible solve; the earliest of equals; an infeasible or unsimulated one never wins.
TEST(PlanningLoop, BestSimulatedIterationIsTheMostLiquidOfTheFeasibleOnes) {
  auto iteration = [](int k, bool simulated, bool feasible, double in_target) {
    LoopIteration it;
    it.k = k;
    it.simulated = simulated;
    it.solve.feasible = feasible;
    it.pass.outcome.in_target = in_target;
    return it;
  };
  std::vector<LoopIteration> its = {iteration(1, false, true, 0.0), iteration(2, true, true, 0.80),
                                    iteration(3, true, true, 0.85), iteration(4, true, true, 0.84),
                                    iteration(5, true, true, 0.85), iteration(6, true, false, 0.99)};
  const LoopIteration* best = best_simulated_iteration(its);
  ASSERT_NE(best, nullptr);
  EXPECT_EQ(best->k, 3);  // 6 is infeasible, 5 only equals 3
  its[0].pass.outcome.in_target = 1.0;  // iteration 1 is never simulated
  EXPECT_EQ(best_simulated_iteration(its)->k, 3);
  EXPECT_EQ(best_simulated_iteration({iteration(1, false, true, 0), iteration(2, true, false, 0.5)}), nullptr);
}

TEST(PlanningLoop, HeldStillKeepsTheLiquidInTheSource) {
  // Upright cup, no motion: every particle stays in the source cavity (the outcome's
  // classification is exact here: particles rest 2+ voxels from the cavity boundary).
  World w = make_world();
  LoopOptions o;
  Trajectory q = tilt(w.problem, 0.0);
  q.q.conservativeResize(31, Eigen::NoChange);  // 0.3 s is enough to settle
  PassResult r = simulate_pass(w.problem, w.liquid, q, o, nullptr, "still");
  EXPECT_EQ(r.outcome.particles, w.liquid.particles.size());
  EXPECT_DOUBLE_EQ(r.outcome.in_source, 1.0);
  EXPECT_EQ(r.valid_streamlines, 0u);  // no free flight while resting
}

TEST(ScenePlanningLoop, TiltedCupPoursIntoTheTankAndTheAnalysisOverlaps) {
  World w = make_world();
  LoopOptions o;
  GuidanceEnergy guide;
  Trajectory q = tilt(w.problem, 2.2);  // 126 degrees
  PassResult r = simulate_pass(w.problem, w.liquid, q, o, &guide, "pour");
  // Fractions partition the particles (exact integer counts divided by the total).
  EXPECT_NEAR(r.outcome.in_target + r.outcome.in_source + r.outcome.spilled, 1.0, 1e-12);
  // Most of the water leaves the cup and lands in the wide tank below its lip.
  EXPECT_LT(r.outcome.in_source, 0.3);
  EXPECT_GT(r.outcome.in_target, 0.6);
  // Streamlines were found, and their c_guide* terms were built during the pass (overlap),
  // not only at its end.
  EXPECT_GT(r.valid_streamlines, w.liquid.particles.size() / 4);
  EXPECT_GT(r.early_terms, 0u);
  EXPECT_EQ(guide.terms(), r.valid_streamlines);
  EXPECT_GT(r.analyser_bytes, 0u);
}
