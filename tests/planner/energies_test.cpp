// Every energy and constraint family against central finite differences (toy_problem.h
// states the tolerance argument), at random trajectories, including ones in collision.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>
#include <iostream>
#include <memory>
#include <random>

#include "kernels/triangle_mesh.h"
#include "planner/energies/constraints.h"
#include "planner/energies/obstacle.h"
#include "planner/energies/pouring.h"
#include "planner/energies/smooth.h"
#include "planner/energies/tilt.h"
#include "planner/energies/trajectory_kinematics.h"
#include "planner/energies/trust_region.h"
#include "planner/optimizer.h"
#include "planner/vdb_distance_field.h"
#include "tests/planner/toy_problem.h"

namespace decant::planner {
namespace {

using testing::gradient_error;
using testing::random_trajectory;
using testing::toy_problem;

constexpr double kTol = 1e-5;  // relative error, issue 6 (justified in toy_problem.h)

double eval(const Energy& e, TrajectoryKinematics& kin, const Eigen::MatrixXd& q,
            Eigen::MatrixXd* g = nullptr) {
  kin.compute(q);
  if (g) g->setZero(q.rows(), q.cols());
  return e.evaluate(kin, g);
}

// Checks `e` at `samples` random trajectories; returns how many had a positive value.
int check_energy(const Energy& e, const PouringProblem& p, unsigned seed, int samples = 4,
                 double spread = 0.8) {
  TrajectoryKinematics kin(p);
  std::mt19937 rng(seed);
  int positive = 0;
  for (int s = 0; s < samples; ++s) {
    const Eigen::MatrixXd q = random_trajectory(p, rng, spread);
    Eigen::MatrixXd g;
    const double v = eval(e, kin, q, &g);
    positive += v > 0;
    const double err = gradient_error([&](const Eigen::MatrixXd& x) { return eval(e, kin, x); }, q, g);
    EXPECT_LT(err, kTol) << e.name() << " sample " << s << " value " << v;
  }
  return positive;
}

TEST(Energies, SmoothGradientAndValue) {
  const PouringProblem p = toy_problem();
  SmoothEnergy e(1.7);
  check_energy(e, p, 1);
  // A ramp q_i = q_1 + i·δ: ½ (N−1) ‖δ‖² (times the weight).
  TrajectoryKinematics kin(p);
  Eigen::MatrixXd q(p.steps(), p.dofs());
  const Eigen::RowVector4d delta(0.01, -0.02, 0.03, 0.0);
  for (int i = 0; i < q.rows(); ++i) q.row(i) = p.q1.transpose() + i * delta;
  EXPECT_NEAR(eval(e, kin, q), 1.7 * 0.5 * (p.steps() - 1) * delta.squaredNorm(), 1e-15);
}

// c_trust = w/2 · (1/N) Σ‖q_i − q^ref_i‖²: its gradient, its value on a uniform offset
// (w/2 ‖δ‖², whatever N: the same offset at twice the rows costs the same), and the
// summed form it replaced at w = 100·N (the scenes' rescaled weights) bitwise.
TEST(Energies, TrustRegionIsAMeanOverRows) {
  const Eigen::RowVector4d delta(0.01, -0.02, 0.03, 0.05);
  for (double duration : {0.1, 0.2}) {
    const PouringProblem p = toy_problem(duration);
    std::mt19937 rng(7);
    const Eigen::MatrixXd ref = random_trajectory(p, rng, 0.5);
    TrustRegionEnergy e(ref, 3.0);
    check_energy(e, p, 2);
    TrajectoryKinematics kin(p);
    const Eigen::MatrixXd q = ref.rowwise() + delta;
    EXPECT_NEAR(eval(e, kin, q), 3.0 * 0.5 * delta.squaredNorm(), 1e-15) << "N = " << p.steps();
    const double n = static_cast<double>(p.steps());
    TrustRegionEnergy scaled(ref, 100.0 * n);
    const Eigen::MatrixXd q2 = random_trajectory(p, rng, 0.5);
    EXPECT_EQ(eval(scaled, kin, q2), 0.5 * 100.0 * (q2 - ref).squaredNorm());
  }
}

TEST(Energies, OrientGradientAndValue) {
  const PouringProblem p = toy_problem();
  OrientEnergy e(1.0);
  check_energy(e, p, 2);
  // All joints at 0: the tip (and the container axis) points up: (Zᵀa)² = 1.
  TrajectoryKinematics kin(p);
  EXPECT_NEAR(eval(e, kin, Eigen::MatrixXd::Zero(p.steps(), p.dofs())), 1.0, 1e-12);
  // Pitch the last joint by 90°: the axis is horizontal at every row: 0.
  Eigen::MatrixXd q = Eigen::MatrixXd::Zero(p.steps(), p.dofs());
  q.col(3).setConstant(M_PI / 2);
  EXPECT_NEAR(eval(e, kin, q), 0.0, 1e-12);
}

TEST(Energies, DirectionGradient) {
  const PouringProblem p = toy_problem();
  DirectionEnergy e(1.0);
  EXPECT_GT(check_energy(e, p, 3), 0);
}

TEST(Energies, HintGradient) {
  const PouringProblem p = toy_problem();
  HintEnergy e(1e3);
  EXPECT_GT(check_energy(e, p, 4), 0);
}

// c_orient toward a tilt past horizontal (problem.pour_tilt, energies/tilt.h).
TEST(Energies, OrientTowardAGivenTilt) {
  PouringProblem p = toy_problem();
  p.pour_tilt = 2.0;  // 115° from up: the axis 25° below horizontal
  OrientEnergy e(1.0);
  check_energy(e, p, 21);
  TrajectoryKinematics kin(p);
  // Upright (a_z = 1): (1 − cos θ_P)². Horizontal (a_z = 0): cos²θ_P.
  EXPECT_NEAR(eval(e, kin, Eigen::MatrixXd::Zero(p.steps(), p.dofs())), std::pow(1.0 - std::cos(2.0), 2), 1e-12);
  Eigen::MatrixXd q = Eigen::MatrixXd::Zero(p.steps(), p.dofs());
  q.col(3).setConstant(M_PI / 2);
  EXPECT_NEAR(eval(e, kin, q), std::pow(std::cos(2.0), 2), 1e-12);
  // The tilt itself: the pitch joints tilt the tip by their sum about y, so j4 = 2.0 rad
  // gives 0 (to rounding).
  q.col(3).setConstant(2.0);
  EXPECT_NEAR(eval(e, kin, q), 0.0, 1e-24);
}

TEST(Energies, TiltScheduleGradientAndValue) {
  PouringProblem p = toy_problem();  // N = 11, P = 5: rows 6..10 are phase 2 (M = 5)
  p.pour_tilt = 1.9;
  p.end_tilt = 2.6;
  TiltScheduleEnergy e(3.0);
  EXPECT_GT(check_energy(e, p, 22), 0);
  const int P = p.phase_steps(), M = p.steps() - 1 - P;
  EXPECT_DOUBLE_EQ(TiltScheduleEnergy::scheduled_tilt(p, P), 1.9);
  EXPECT_DOUBLE_EQ(TiltScheduleEnergy::scheduled_tilt(p, p.steps() - 1), 2.6);
  // Upright at every row (a_z = 1): w/M Σ (1 − cos θ*(i))², θ* linear in i.
  TrajectoryKinematics kin(p);
  double expected = 0;
  for (int i = P + 1; i < p.steps(); ++i) expected += std::pow(1.0 - std::cos(1.9 + 0.7 * (i - P) / M), 2);
  EXPECT_NEAR(eval(e, kin, Eigen::MatrixXd::Zero(p.steps(), p.dofs())), 3.0 / M * expected, 1e-12);
  // Following the schedule exactly (tip pitch = θ*(i) through j4): 0.
  Eigen::MatrixXd q = Eigen::MatrixXd::Zero(p.steps(), p.dofs());
  for (int i = P + 1; i < p.steps(); ++i) q(i, 3) = TiltScheduleEnergy::scheduled_tilt(p, i);
  EXPECT_NEAR(eval(e, kin, q), 0.0, 1e-24);
}

TEST(Energies, HoldGradientAndValue) {
  PouringProblem p = toy_problem();
  p.hint_height = 0.05;
  HoldEnergy e(50.0);
  EXPECT_GT(check_energy(e, p, 23), 0);
  // A constant trajectory: w ‖h_Os0 − c(q_1)‖² (the mean over phase-2 rows of one value).
  TrajectoryKinematics kin(p);
  const Eigen::MatrixXd q = Eigen::MatrixXd::Zero(p.steps(), p.dofs());
  kin.compute(q);
  const double d2 = (p.hint_target() - kin.opening(0)).squaredNorm();
  EXPECT_NEAR(eval(e, kin, q), 50.0 * d2, 1e-12 * 50.0 * d2);
}

TEST(Energies, SpillGuardGate) {
  // g is 0 up to r, 1 from 2r, C¹: its slope matches central differences everywhere and
  // is continuous at both knots (0 there). Tolerance away from the knots: truncation
  // h²/6·|g‴| = 1e-14/6·12/r³ ≈ 3e-10 and rounding 1e-16/h = 1e-9, far below 1e-6. At a
  // knot g″ jumps by 6/r², so a central difference there is off by ~1.5h/r² ≈ 1e-4: the
  // knots are checked by the slope's limit instead.
  const double r = 0.04;
  for (double d : {0.0, 0.02, 0.045, 0.06, 0.075, 0.1}) {
    double slope = 0;
    const double g = SpillGuardEnergy::gate(d, r, &slope);
    EXPECT_GE(g, 0.0);
    EXPECT_LE(g, 1.0);
    const double h = 1e-7;
    const double fd = (SpillGuardEnergy::gate(d + h, r) - SpillGuardEnergy::gate(d - h, r)) / (2 * h);
    EXPECT_NEAR(slope, fd, 1e-6) << "d = " << d;
  }
  EXPECT_EQ(SpillGuardEnergy::gate(r, r), 0.0);
  EXPECT_EQ(SpillGuardEnergy::gate(2 * r, r), 1.0);
  for (double d : {r, 2 * r}) {  // slope → 0 from both sides: 6x(1 − x)/r at x = 1e-9
    double below = 1, above = 1;
    SpillGuardEnergy::gate(d - 1e-9 * r, r, &below);
    SpillGuardEnergy::gate(d + 1e-9 * r, r, &above);
    EXPECT_LT(std::abs(below), 1e-6);
    EXPECT_LT(std::abs(above), 1e-6);
  }
  EXPECT_DOUBLE_EQ(SpillGuardEnergy::gate(1.5 * r, r), 0.5);
}

TEST(Energies, SpillGuardGradientAndValue) {
  PouringProblem p = toy_problem();
  p.spill_tilt = 0.3;     // most random samples tilt past it: the hinge is active
  p.spill_radius = 0.15;  // the opening's distance from the target's axis spans the gate
  SpillGuardEnergy e(2.0);
  EXPECT_GT(check_energy(e, p, 24, 8), 0);
  // Some sampled rows must lie on the gate's slope (0 < g < 1), or that part is untested.
  {
    TrajectoryKinematics kin(p);
    std::mt19937 rng(24);
    int on_slope = 0;
    for (int s = 0; s < 8; ++s) {
      kin.compute(random_trajectory(p, rng, 0.8));
      for (int i = 1; i <= p.phase_steps(); ++i) {
        const double g = SpillGuardEnergy::gate((kin.opening(i) - p.target_opening).head<2>().norm(), p.spill_radius);
        on_slope += g > 0 && g < 1;
      }
    }
    EXPECT_GT(on_slope, 0);
  }
  TrajectoryKinematics kin(p);
  Eigen::MatrixXd q = Eigen::MatrixXd::Zero(p.steps(), p.dofs());
  // Upright: never past the spill angle: 0.
  EXPECT_EQ(eval(e, kin, q), 0.0);
  // Horizontal on every row, θ_s = 60° (cos 0.5), far from the target (r tiny, g = 1):
  // w/P Σ_{i=1}^{P} 0.5² = 0.25 w.
  p.spill_tilt = M_PI / 3;
  p.spill_radius = 1e-4;
  q.col(3).setConstant(M_PI / 2);
  TrajectoryKinematics kin2(p);
  EXPECT_NEAR(eval(e, kin2, q), 0.25 * 2.0, 1e-12);
  // The same with the whole plane "near" the target (r huge, g = 0): no penalty.
  p.spill_radius = 1e3;
  TrajectoryKinematics kin3(p);
  EXPECT_EQ(eval(e, kin3, q), 0.0);
}

TEST(Energies, StaticObstacleGradientPlaneInCollision) {
  PouringProblem p = toy_problem();
  p.field = std::make_shared<testing::PlaneField>(0.55);  // cuts through the arm's spheres
  ObstacleEnergy e(ObstacleEnergy::Part::Static, 1.3);
  EXPECT_EQ(check_energy(e, p, 5), 4) << "every sample must have spheres within ε of the plane";
}

TEST(Energies, StaticObstacleGradientBallInCollision) {
  PouringProblem p = toy_problem();
  p.field = std::make_shared<testing::BallField>(Eigen::Vector3d(0.2, 0.0, 0.75), 0.15);
  ObstacleEnergy e(ObstacleEnergy::Part::Static, 1.0);
  EXPECT_GT(check_energy(e, p, 6, 6), 0);
}

TEST(Energies, SelfCollisionGradientInCollision) {
  PouringProblem p = toy_problem();
  p.safety_margin = 0.5;  // large: pairs (link 2, container) overlap in every sample
  ObstacleEnergy e(ObstacleEnergy::Part::Self, 1.0);
  EXPECT_EQ(check_energy(e, p, 7), 4);
}

TEST(Energies, ObstacleValueIsIndependentOfThreadCount) {
  PouringProblem p = toy_problem(3.0);  // N = 301: many row blocks
  p.field = std::make_shared<testing::PlaneField>(0.55);
  ObstacleEnergy e(ObstacleEnergy::Part::Static);
  TrajectoryKinematics kin(p);
  std::mt19937 rng(8);
  const Eigen::MatrixXd q = random_trajectory(p, rng, 0.8);
  Eigen::MatrixXd g1, g2;
  double v1, v2;
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    v1 = eval(e, kin, q, &g1);
  }
  {
    tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
    TrajectoryKinematics kin2(p);
    v2 = eval(e, kin2, q, &g2);
  }
  EXPECT_GT(v1, 0.0);
  EXPECT_EQ(v1, v2);  // bitwise: per-row partials summed in row order
  EXPECT_EQ((g1 - g2).cwiseAbs().maxCoeff(), 0.0);
}

// Each aggregated block c_b of every family against finite differences.
void check_family(const ConstraintFamily& fam, const PouringProblem& p, unsigned seed,
                  double spread, int blocks = 3) {
  TrajectoryKinematics kin(p);
  std::mt19937 rng(seed);
  int violated = 0;
  for (int s = 0; s < 3; ++s) {
    const Eigen::MatrixXd q = random_trajectory(p, rng, spread);
    kin.compute(q);
    std::vector<double> c(blocks);
    std::vector<Eigen::MatrixXd> g(blocks, Eigen::MatrixXd::Zero(p.steps(), p.dofs()));
    fam.aggregate(kin, blocks, c.data(), &g);
    for (int b = 0; b < blocks; ++b) {
      violated += c[b] > 0;
      auto f = [&](const Eigen::MatrixXd& x) {
        kin.compute(x);
        std::vector<double> cc(blocks);
        fam.aggregate(kin, blocks, cc.data(), nullptr);
        return cc[b];
      };
      if (c[b] > 0) {
        EXPECT_LT(gradient_error(f, q, g[b]), kTol) << fam.name() << " block " << b;
      }
    }
  }
  EXPECT_GT(violated, 0) << fam.name() << ": the samples must violate some constraint";
}

TEST(Constraints, VelocityGradient) { check_family(VelocityLimits(), toy_problem(), 11, 0.05); }
TEST(Constraints, PositionGradient) {
  PouringProblem p = toy_problem();
  p.lower = Eigen::Vector4d::Constant(-0.2);
  p.upper = Eigen::Vector4d(0.3, 0.5, 0.8, 0.6);
  p.q1 = Eigen::Vector4d(0.0, 0.3, 0.6, 0.4);
  check_family(PositionLimits(), p, 12, 0.6);
}
TEST(Constraints, ObstacleClearanceGradient) {
  PouringProblem p = toy_problem();
  p.field = std::make_shared<testing::PlaneField>(0.55);
  check_family(ObstacleClearance(), p, 13, 0.8);
}
TEST(Constraints, SelfClearanceGradient) {
  PouringProblem p = toy_problem();
  p.safety_margin = 0.3;
  check_family(SelfClearance(), p, 14, 0.8);
}

TEST(Constraints, WorstNamesJointAndStep) {
  PouringProblem p = toy_problem();
  TrajectoryKinematics kin(p);
  Eigen::MatrixXd q = p.q1.transpose().replicate(p.steps(), 1);
  q(4, 2) += 0.05;  // rows 3->4 and 4->5 move joint j3 at 5 rad/s > 1.5 rad/s
  kin.compute(q);
  const Violation v = VelocityLimits().worst(kin);
  EXPECT_NEAR(v.amount, 0.05 / 0.01 - 1.5, 1e-9);
  EXPECT_EQ(v.step, 4);
  EXPECT_NE(v.where.find("j3"), std::string::npos) << v.where;
}

// The optimizer's objective in NLopt's variables (both parameterizations) against finite
// differences: the chain rule through q_i = q_1 + Σ Δq_k.
class Parameterizations : public ::testing::TestWithParam<Parameterization> {};

TEST_P(Parameterizations, ObjectiveGradientInVariables) {
  PouringProblem p = toy_problem();
  p.field = std::make_shared<testing::PlaneField>(0.55);
  p.solver.parameterization = GetParam();
  TrajectoryOptimizer opt(p);
  opt.add_energy(std::make_unique<ObstacleEnergy>(ObstacleEnergy::Part::Static));
  opt.add_energy(std::make_unique<ObstacleEnergy>(ObstacleEnergy::Part::Self));
  opt.add_energy(std::make_unique<SmoothEnergy>());
  opt.add_energy(std::make_unique<OrientEnergy>());
  opt.add_energy(std::make_unique<DirectionEnergy>());
  opt.add_energy(std::make_unique<HintEnergy>(1e3));
  std::mt19937 rng(21);
  const Eigen::MatrixXd q = random_trajectory(p, rng, 0.5);
  const int nv = (p.steps() - 1) * p.dofs();
  std::vector<double> x(nv), gx(nv);
  opt.to_variables(q, x.data());
  Eigen::MatrixXd qq, gq;
  opt.to_trajectory(x.data(), qq);
  EXPECT_LT((qq - q).cwiseAbs().maxCoeff(), 1e-12);
  opt.evaluate(qq, &gq);
  opt.gradient_to_variables(gq, gx.data());
  auto f = [&](std::vector<double> xv) {
    opt.to_trajectory(xv.data(), qq);
    return opt.evaluate(qq);
  };
  double worst = 0, scale = 0;
  for (int k = 0; k < nv; ++k) {
    std::vector<double> xp = x, xm = x;
    xp[k] += 1e-6;
    xm[k] -= 1e-6;
    worst = std::max(worst, std::abs((f(xp) - f(xm)) / 2e-6 - gx[k]));
    scale = std::max(scale, std::abs(gx[k]));
  }
  EXPECT_LT(worst / scale, kTol);
}

INSTANTIATE_TEST_SUITE_P(Both, Parameterizations,
                         ::testing::Values(Parameterization::Increments, Parameterization::Positions));

// TrajectoryKinematics' bounded distance queries (trajectory_kinematics.h): exact wherever
// an energy or constraint can use the distance, a lower bound elsewhere.
TEST(KinematicsBound, ExactNearObstaclesLowerBoundElsewhere) {
  PouringProblem p = testing::toy_problem(2.0, 0.01, 1.0);  // N = 201
  // A smooth sweep: consecutive rows are millimetres apart, so the bound is used.
  Eigen::MatrixXd q(p.steps(), p.dofs());
  for (int i = 0; i < q.rows(); ++i)
    for (int j = 0; j < q.cols(); ++j)
      q(i, j) = p.q1[j] + (i == 0 ? 0.0 : 0.6 * std::sin(6.0 * i / q.rows() + j));
  // A 0.3 m cube whose top face is 2 mm inside the last sphere's threshold at row 100.
  const int k_last = static_cast<int>(p.spheres.spheres.size()) - 1;
  Eigen::Vector3d c;
  {
    TrajectoryKinematics k0(p);  // no field yet
    k0.compute(q);
    c = k0.centre(100, k_last);
  }
  const double top = c.z() - p.spheres.spheres[k_last].radius - p.safety_margin - 0.002;
  kernels::TriangleMesh box = kernels::box_mesh(Eigen::Vector3d(0.3, 0.3, 0.3));
  for (auto& v : box.vertices) v += Eigen::Vector3d(c.x(), c.y(), top - 0.15);
  VdbDistanceField::Options o;
  o.voxel_size = 0.01;
  o.max_distance = 0.2;
  p.field = std::make_shared<VdbDistanceField>(box, o);
  TrajectoryKinematics kin(p);
  kin.compute(q);
  int near = 0, bounded = 0, checked = 0;
  for (int i = 0; i < kin.steps(); ++i)
    for (int k = 0; k < kin.spheres(); ++k) {
      if (!kin.sphere_moves(k)) continue;
      const double exact = p.field->distance(kin.centre(i, k));
      const double got = kin.distance(i, k);
      const double threshold =
          p.spheres.spheres[k].radius + p.safety_margin + TrajectoryKinematics::kExactBand;
      ++checked;
      // Tolerances: 1e-12 m where exact (the same query), none for the bound (≤ exact).
      EXPECT_LE(got, exact + 1e-12) << "row " << i << " sphere " << k;
      if (exact < threshold) {
        ++near;
        EXPECT_NEAR(got, exact, 1e-12) << "row " << i << " sphere " << k;
      }
      if (got < exact - 1e-12) {
        ++bounded;
        EXPECT_GT(got, threshold) << "a bound below the threshold: row " << i << " sphere " << k;
      }
    }
  std::cout << checked << " sphere-rows, " << near << " near an obstacle, " << bounded
            << " bounded, " << kin.field_queries() << " field queries\n";
  EXPECT_GT(near, 0);     // the sweep brings spheres near the box
  EXPECT_GT(bounded, 0);  // and the bound spares queries elsewhere
  EXPECT_LT(kin.field_queries(), checked);
}

}  // namespace
}  // namespace decant::planner
