// c_guide* (paper §4.2): value against hand-computed distances, gradient against central
// finite differences.
#include "planner/energies/guidance.h"

#include <gtest/gtest.h>

#include <random>

#include "planner/energies/trajectory_kinematics.h"

using namespace decant::planner;

namespace {

// A spatial 4-joint arm (axes z, y, y, x) with a tip link: non-planar, so the container's
// rotation enters every coordinate of the gradient.
RobotModel spatial_arm() {
  RobotModel m;
  m.name = "spatial";
  for (const char* n : {"base", "l1", "l2", "l3", "l4", "tip"}) m.links.push_back({n, -1, {}});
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
  add("j1", JointType::Revolute, 0, 1, {0, 0, 0.3}, Eigen::Vector3d::UnitZ());
  add("j2", JointType::Revolute, 1, 2, {0, 0, 0.2}, Eigen::Vector3d::UnitY());
  add("j3", JointType::Revolute, 2, 3, {0.4, 0, 0}, Eigen::Vector3d::UnitY());
  add("j4", JointType::Revolute, 3, 4, {0.3, 0, 0}, Eigen::Vector3d::UnitX());
  add("jt", JointType::Fixed, 4, 5, {0.1, 0, 0}, Eigen::Vector3d::UnitZ());
  m.set_tip("tip");
  return m;
}

PouringProblem problem() {
  PouringProblem p;
  p.robot = spatial_arm();
  p.tip_T_container.translation() = Eigen::Vector3d(0.05, 0.0, 0.02);
  p.tip_T_container.rotate(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()));
  p.target_opening = Eigen::Vector3d(0.6, 0.2, 0.1);
  p.duration = 0.2;
  p.dt = 0.01;
  p.phase1_duration = 0.1;
  p.q1 = Eigen::VectorXd::Zero(4);
  p.fill_limits_from_robot();
  return p;
}

// One c_guide* term: a particle's free-flight curve (container frame) from a row on.
struct Term {
  std::size_t particle;
  int row;
  std::vector<Eigen::Vector3d> curve;
};

// 30 random free-fall curves of 8 points on rows 1..15.
std::vector<Term> random_free_fall_terms(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Term> terms;
  for (std::size_t j = 0; j < 30; ++j) {
    Term t{j, 1 + static_cast<int>(j % 15), {}};
    Eigen::Vector3d x(0.02 * u(rng), 0.02 * u(rng), 0.1), v(0.5 * u(rng), 0.5 * u(rng), 0.3);
    for (int k = 0; k < 8; ++k) {
      const double s = 0.03 * k;
      t.curve.push_back(x + v * s + 0.5 * Eigen::Vector3d(0, 0, -9.81) * s * s);
    }
    terms.push_back(std::move(t));
  }
  return terms;
}

void add_terms(GuidanceEnergy& e, const std::vector<Term>& terms) {
  for (const Term& t : terms) e.add_term(t.particle, t.row, t.curve);
}

// The spatial arm's problem and its kinematics, shared by the tests below.
class GuidanceTest : public testing::Test {
 protected:
  // A random trajectory (entries uniform in [-1, 1]), its kinematics computed.
  Eigen::MatrixXd random_q(std::mt19937& rng) {
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    Eigen::MatrixXd q(p.steps(), 4);
    for (int i = 0; i < q.size(); ++i) q.data()[i] = u(rng);
    kin.compute(q);
    return q;
  }
  // The container's pose at `row` of q (world <- container), by forward kinematics.
  Eigen::Isometry3d container_pose(const Eigen::MatrixXd& q, int row) {
    forward_kinematics(p.robot, data, q.row(row).transpose());
    return data.link_pose[p.robot.tip_link] * p.tip_T_container;
  }
  PouringProblem p = problem();
  TrajectoryKinematics kin{p};
  RobotData data{p.robot};
};

}  // namespace

TEST(Guidance, DistanceToPolyline) {
  std::vector<Eigen::Vector3d> c{{0, 0, 0}, {1, 0, 0}, {1, 1, 0}};
  Eigen::Vector3d y;
  EXPECT_DOUBLE_EQ(distance_to_polyline(c, {0.5, 0.3, 0}, &y), 0.3);
  EXPECT_TRUE(y.isApprox(Eigen::Vector3d(0.5, 0, 0)));
  EXPECT_DOUBLE_EQ(distance_to_polyline(c, {2, 2, 0}), std::sqrt(2.0));  // beyond the end
  EXPECT_DOUBLE_EQ(distance_to_polyline({{1, 2, 3}}, {1, 2, 5}), 2.0);    // single point
}

TEST_F(GuidanceTest, ValueIsDistanceOfPosedCurve) {
  Eigen::MatrixXd q = Eigen::MatrixXd::Zero(p.steps(), 4);
  kin.compute(q);
  // At q = 0 the tip is at (0.8, 0, 0.5) with identity orientation; the container origin at
  // tip + (0.05, 0, 0.02). A one-point "curve" at the container origin:
  GuidanceEnergy e(2.0);
  e.add_term(0, 3, {Eigen::Vector3d::Zero()});
  const double expected = 2.0 * (Eigen::Vector3d(0.85, 0, 0.52) - p.target_opening).norm();
  EXPECT_NEAR(e.evaluate(kin, nullptr), expected, 1e-12);
  // Re-adding the same particle replaces its term.
  e.add_term(0, 3, {Eigen::Vector3d::Zero()});
  EXPECT_EQ(e.terms(), 1u);
}

TEST_F(GuidanceTest, GradientMatchesCentralDifferences) {
  // Tolerance 1e-5 relative (the bar for every energy): central differences with
  // h = 1e-6 have truncation error ~h² |d³E| ≈ 1e-12 and rounding ~1e-16/h ≈ 1e-10,
  // both far below it, away from the kinks of the distance (segment switches).
  std::mt19937 rng(7);
  const Eigen::MatrixXd q = random_q(rng);
  GuidanceEnergy e(1.5);
  add_terms(e, random_free_fall_terms(rng));
  Eigen::MatrixXd g = Eigen::MatrixXd::Zero(q.rows(), q.cols());
  const double e0 = e.evaluate(kin, &g);
  EXPECT_GT(e0, 0.0);
  const double h = 1e-6;
  double worst = 0;
  for (int i = 0; i < q.rows(); ++i)
    for (int d = 0; d < q.cols(); ++d) {
      Eigen::MatrixXd qp = q, qm = q;
      qp(i, d) += h;
      qm(i, d) -= h;
      kin.compute(qp);
      const double ep = e.evaluate(kin, nullptr);
      kin.compute(qm);
      const double em = e.evaluate(kin, nullptr);
      const double fd = (ep - em) / (2 * h);
      worst = std::max(worst, std::abs(fd - g(i, d)) / std::max(1.0, std::abs(fd)));
    }
  EXPECT_LT(worst, 1e-5);
  // Rows without a term get no gradient.
  EXPECT_EQ(g.row(0).norm(), 0.0);
  EXPECT_EQ(g.row(20).norm(), 0.0);
}


// The mean scale is the sum divided by the number of terms, value and gradient (to
// rounding: the same partials, one more multiplication).
TEST_F(GuidanceTest, MeanIsSumOverTermCount) {
  std::mt19937 rng(11);
  const Eigen::MatrixXd q = random_q(rng);
  GuidanceEnergy sum(2.0, GuidanceEnergy::Scale::Sum), mean(2.0, GuidanceEnergy::Scale::Mean);
  const std::vector<Term> terms = random_free_fall_terms(rng);
  add_terms(sum, terms);
  add_terms(mean, terms);
  Eigen::MatrixXd gs = Eigen::MatrixXd::Zero(q.rows(), 4), gm = gs;
  const double vs = sum.evaluate(kin, &gs), vm = mean.evaluate(kin, &gm);
  EXPECT_NEAR(vm, vs / 30.0, 1e-14 * vs);
  EXPECT_LT((gm - gs / 30.0).norm(), 1e-13 * gs.norm());
  EXPECT_GT(gs.norm(), 0.0);
}

// The per-row wrench (one Jacobian product per row) equals the per-term sum of
// −J_yᵀ (c − y)/‖c − y‖ with J_y from forward kinematics at each term's row (the direct
// form of the envelope-theorem gradient, guidance.h), and the value equals the distances
// of the curves (rounded to float, as the energy stores them) transformed to world.
// Tolerance 1e-12 relative: the two differ only in the order of floating-point operations.
TEST_F(GuidanceTest, RowWrenchEqualsPerTermJacobians) {
  std::mt19937 rng(5);
  const Eigen::MatrixXd q = random_q(rng);
  GuidanceEnergy e(1.0, GuidanceEnergy::Scale::Sum);
  const std::vector<Term> terms = random_free_fall_terms(rng);
  add_terms(e, terms);
  Eigen::MatrixXd g = Eigen::MatrixXd::Zero(q.rows(), 4);
  const double v = e.evaluate(kin, &g);
  // The direct form, term by term.
  Eigen::MatrixXd g_direct = Eigen::MatrixXd::Zero(q.rows(), 4);
  double v_direct = 0.0;
  Eigen::Matrix3Xd J(3, 4);
  for (const Term& t : terms) {
    const Eigen::Isometry3d T = container_pose(q, t.row);  // leaves `data` at the term's row
    std::vector<Eigen::Vector3d> curve = t.curve;
    for (auto& c : curve) c = T * c.cast<float>().cast<double>();  // the energy keeps floats
    Eigen::Vector3d y;
    const double d = distance_to_polyline(curve, p.target_opening, &y);
    v_direct += d;
    point_jacobian(p.robot, data, p.robot.tip_link, y, J);
    g_direct.row(t.row) += (-J.transpose() * ((p.target_opening - y) / d)).transpose();
  }
  EXPECT_NEAR(v, v_direct, 1e-12 * v_direct);
  EXPECT_LT((g - g_direct).norm(), 1e-12 * g_direct.norm());
  EXPECT_GT(g_direct.norm(), 0.0);
}

// The chunked search (bounding spheres per 8 segments, guidance.h) finds the same minimum
// as visiting every segment: 400 curves of 1 to 70 points (1 to 9 chunks), bent and
// folded so the closest point lies anywhere along them, at random rows and poses.
// Tolerance 1e-12 relative (the world transform's rounding); a pruning bug that skips the
// chunk holding the minimum overestimates a distance by far more.
TEST_F(GuidanceTest, ChunkedSearchEqualsEverySegment) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::MatrixXd q = random_q(rng);
  GuidanceEnergy e(1.0, GuidanceEnergy::Scale::Sum);
  double expected = 0.0;
  for (std::size_t j = 0; j < 400; ++j) {
    const int points = 1 + static_cast<int>(j % 70), row = 1 + static_cast<int>(j % 19);
    std::vector<Eigen::Vector3d> curve;
    Eigen::Vector3d x(0.3 * u(rng), 0.3 * u(rng), 0.3 * u(rng));
    for (int k = 0; k < points; ++k) {
      x += Eigen::Vector3d(0.05 * u(rng), 0.05 * u(rng), 0.05 * u(rng));
      curve.push_back(x);
    }
    e.add_term(j, row, curve);
    const Eigen::Isometry3d T = container_pose(q, row);
    for (auto& c : curve) c = T * c.cast<float>().cast<double>();
    expected += distance_to_polyline(curve, p.target_opening);
  }
  EXPECT_NEAR(e.evaluate(kin, nullptr), expected, 1e-12 * expected);
}
