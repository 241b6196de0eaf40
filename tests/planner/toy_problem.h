// Test helpers: a small hand-built arm (the RobotModel struct is public), analytic
// distance fields and a central-difference gradient check.
#pragma once

#include <Eigen/Geometry>

#include <cmath>
#include <functional>
#include <memory>
#include <random>

#include "planner/distance_field.h"
#include "planner/problem.h"

namespace decant::planner::testing {

// Unsigned distance to the plane z = height (gradient ±e_z, undefined on the plane).
class PlaneField final : public DistanceField {
 public:
  explicit PlaneField(double height) : h_(height) {}
  double distance(const Eigen::Vector3d& p, Eigen::Vector3d* g) const override {
    if (g) *g = Eigen::Vector3d(0, 0, p.z() >= h_ ? 1.0 : -1.0);
    return std::abs(p.z() - h_);
  }
  double max_distance() const override { return 1e9; }

 private:
  double h_;
};

// Unsigned distance to the surface of a ball (centre c, radius r).
class BallField final : public DistanceField {
 public:
  BallField(Eigen::Vector3d c, double r) : c_(std::move(c)), r_(r) {}
  double distance(const Eigen::Vector3d& p, Eigen::Vector3d* g) const override {
    const Eigen::Vector3d v = p - c_;
    const double n = v.norm();
    const double s = n >= r_ ? 1.0 : -1.0;
    if (g) *g = n > 0 ? Eigen::Vector3d(s * v / n) : Eigen::Vector3d::Zero();
    return std::abs(n - r_);
  }
  double max_distance() const override { return 1e9; }

 private:
  Eigen::Vector3d c_;
  double r_;
};

// A 4-DOF arm: yaw (z) at the base, then three pitch joints (y), links of 0.35 m, the
// tip link holding a "container" whose opening is 0.1 m along the tip's x axis.
inline RobotModel toy_arm() {
  RobotModel m;
  m.name = "toy";
  auto link = [&](const std::string& name, int parent_joint) {
    Link l;
    l.name = name;
    l.parent_joint = parent_joint;
    m.links.push_back(l);
  };
  auto joint = [&](const std::string& name, int parent, int child, Eigen::Vector3d xyz,
                   Eigen::Vector3d axis) {
    Joint j;
    j.name = name;
    j.type = JointType::Revolute;
    j.parent_link = parent;
    j.child_link = child;
    j.origin = Eigen::Translation3d(xyz) * Eigen::Isometry3d::Identity();
    j.axis = axis;
    j.lower = -2.5;
    j.upper = 2.5;
    j.velocity = 1.5;
    m.joints.push_back(j);
  };
  link("base", -1);
  for (int k = 1; k <= 4; ++k) link("l" + std::to_string(k), k - 1);
  joint("j1", 0, 1, {0, 0, 0.2}, Eigen::Vector3d::UnitZ());
  joint("j2", 1, 2, {0, 0, 0.1}, Eigen::Vector3d::UnitY());
  joint("j3", 2, 3, {0, 0, 0.35}, Eigen::Vector3d::UnitY());
  joint("j4", 3, 4, {0, 0, 0.35}, Eigen::Vector3d::UnitY());
  m.set_tip("l4");
  return m;
}

// The toy arm with spheres on links 2..4 and the container, a problem of N rows.
inline PouringProblem toy_problem(double duration = 0.1, double dt = 0.01, double t_p1 = 0.05) {
  PouringProblem p;
  p.robot = toy_arm();
  auto sphere = [&](int link, Eigen::Vector3d c, double r, bool container = false) {
    p.spheres.spheres.push_back({link, c, r, container});
  };
  sphere(2, {0, 0, 0.15}, 0.06);
  sphere(2, {0, 0, 0.30}, 0.06);
  sphere(3, {0, 0, 0.15}, 0.05);
  sphere(3, {0, 0, 0.30}, 0.05);
  sphere(4, {0.0, 0, 0.08}, 0.05, true);
  sphere(4, {0.05, 0, 0.12}, 0.05, true);
  // Self pairs: spheres of links two apart (links 2 and 4).
  p.spheres.self_pairs = {{0, 4}, {0, 5}, {1, 4}, {1, 5}};
  p.tip_T_container = Eigen::Translation3d(0, 0, 0.1) * Eigen::Isometry3d::Identity();
  p.source_opening = Eigen::Vector3d(0.1, 0, 0.05);
  p.target_opening = Eigen::Vector3d(0.45, 0.2, 0.35);
  p.duration = duration;
  p.dt = dt;
  p.phase1_duration = t_p1;
  p.safety_margin = 0.02;
  p.q1 = Eigen::Vector4d(0.0, 0.3, 0.6, 0.4);
  p.fill_limits_from_robot();
  return p;
}

// Random trajectory around q1 (row 0 = q1), entries q1 + U(-spread, spread) per row.
inline Eigen::MatrixXd random_trajectory(const PouringProblem& p, std::mt19937& rng,
                                         double spread) {
  std::uniform_real_distribution<double> u(-spread, spread);
  Eigen::MatrixXd q(p.steps(), p.dofs());
  for (int i = 0; i < q.rows(); ++i)
    for (int j = 0; j < q.cols(); ++j) q(i, j) = p.q1[j] + (i == 0 ? 0.0 : u(rng));
  return q;
}

// Norm-wise relative error ‖g_fd − g‖_∞ / max(‖g‖_∞, floor) of `grad` against central
// differences of f over every entry of rows 1..N-1 (row 0 is fixed).
//
// Tolerance rationale for the callers' 1e-5: with h = 1e-6 the truncation error of a
// central difference is h²/6·|f'''| ≈ 1e-13 for our O(1)–O(1e3) curvatures and the rounding
// error ε_mach·|f|/h ≈ 2e-10·|f|, both ≥ 4 orders below 1e-5·‖g‖ for |f| ≲ 10‖g‖. Kinks
// (the hinge max(·,0), |Δq|) lie within ±h of a random sample with probability ~1e-6 per
// term, and the seeds are fixed.
inline double gradient_error(const std::function<double(const Eigen::MatrixXd&)>& f,
                             const Eigen::MatrixXd& q, const Eigen::MatrixXd& grad,
                             double floor = 1e-8, double h = 1e-6) {
  Eigen::MatrixXd fd = Eigen::MatrixXd::Zero(q.rows(), q.cols());
  Eigen::MatrixXd x = q;
  for (int i = 1; i < q.rows(); ++i)
    for (int j = 0; j < q.cols(); ++j) {
      x(i, j) = q(i, j) + h;
      const double fp = f(x);
      x(i, j) = q(i, j) - h;
      const double fm = f(x);
      x(i, j) = q(i, j);
      fd(i, j) = (fp - fm) / (2 * h);
    }
  Eigen::MatrixXd g = grad;
  g.row(0).setZero();
  return (fd - g).cwiseAbs().maxCoeff() / std::max(g.cwiseAbs().maxCoeff(), floor);
}

}  // namespace decant::planner::testing
