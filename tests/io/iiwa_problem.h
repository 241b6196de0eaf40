// A hand-built pouring problem on the real iiwa14 (Drake's sphere-collision URDF): a table,
// a glass on it, a bottle grasped from the side by link 7. Used by the scene tests and the
// planner benchmark until the bundled scene (bench/scenes/iiwa_bottle_glass.json) exists.
//
// Frames (world z up, robot base at the origin): table top z = 0, x ∈ [0.3, 1.1],
// y ∈ [−0.6, 0.6], 5 cm thick; glass: solid cylinder r = 3.5 cm, h = 10 cm at (0.6, −0.3);
// target opening centre 6 cm above its rim (the spheres must stay ε clear of the glass, so
// the bottle's mouth cannot sit in the rim's plane). Bottle (≈ pyrobolearn bottle1,
// 7.3 × 24.6 cm): container frame at its centre, z = its axis, opening 12.3 cm up; held
// with its axis along link 7's x axis, 15 cm out along link 7's z (the flange axis).
#pragma once

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "io/urdf_loader.h"
#include "kernels/error.h"
#include "planner/distance_field.h"
#include "planner/problem.h"

namespace decant::testing {

// |signed distance| of a union of solid boxes and vertical capped cylinders; gradient by
// central differences of the signed distance (h = 1e-7 m: error ~1e-8, well below what
// the optimizer resolves), flipped inside so that it is ∇ of the unsigned distance.
class PrimitiveField final : public planner::DistanceField {
 public:
  void add_box(Eigen::Vector3d lo, Eigen::Vector3d hi) { boxes_.push_back({lo, hi}); }
  void add_cylinder(Eigen::Vector3d bottom, double r, double h) { cyl_.push_back({bottom, r, h}); }
  double sdf(const Eigen::Vector3d& p) const {
    double d = 1e9;
    for (const auto& b : boxes_) {
      const Eigen::Vector3d c = 0.5 * (b.lo + b.hi), e = 0.5 * (b.hi - b.lo);
      const Eigen::Vector3d q = (p - c).cwiseAbs() - e;
      d = std::min(d, q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0));
    }
    for (const auto& c : cyl_) {
      const double dr = (p.head<2>() - c.bottom.head<2>()).norm() - c.r;
      const double dz = std::abs(p.z() - (c.bottom.z() + 0.5 * c.h)) - 0.5 * c.h;
      d = std::min(d, std::hypot(std::max(dr, 0.0), std::max(dz, 0.0)) + std::min(std::max(dr, dz), 0.0));
    }
    return d;
  }
  double distance(const Eigen::Vector3d& p, Eigen::Vector3d* g) const override {
    const double s = sdf(p);
    if (g) {
      const double h = 1e-7;
      for (int k = 0; k < 3; ++k) {
        Eigen::Vector3d a = p, b = p;
        a[k] += h;
        b[k] -= h;
        (*g)[k] = (sdf(a) - sdf(b)) / (2 * h);
      }
      if (s < 0) *g = -*g;
    }
    return std::abs(s);
  }
  double max_distance() const override { return 1e9; }

 private:
  struct Box { Eigen::Vector3d lo, hi; };
  struct Cyl { Eigen::Vector3d bottom; double r, h; };
  std::vector<Box> boxes_;
  std::vector<Cyl> cyl_;
};

inline std::string iiwa_urdf() {
  return std::string(DECANT_TEST_DATA_DIR) + "/robots/iiwa14-drake/iiwa14_spheres_collision.urdf";
}

// Damped Gauss–Newton IK: container centre at `p`, container axis along `axis`.
inline Eigen::VectorXd iiwa_ik(const planner::PouringProblem& pb, const Eigen::VectorXd& q0,
                               const Eigen::Vector3d& p, const Eigen::Vector3d& axis) {
  const auto& m = pb.robot;
  planner::RobotData data(m);
  Eigen::VectorXd q = q0;
  Eigen::Matrix3Xd Jp(3, m.dofs()), Jw(3, m.dofs());
  for (int it = 0; it < 200; ++it) {
    planner::forward_kinematics(m, data, q);
    const Eigen::Isometry3d T = data.link_pose[m.tip_link] * pb.tip_T_container;
    const Eigen::Vector3d x = T.translation(), a = T.linear().col(2);
    planner::point_jacobian(m, data, m.tip_link, x, Jp);
    planner::angular_jacobian(m, data, m.tip_link, Jw);
    Eigen::MatrixXd J(6, m.dofs());
    J.topRows(3) = Jp;
    for (int d = 0; d < m.dofs(); ++d) J.block<3, 1>(3, d) = Jw.col(d).cross(a);
    Eigen::VectorXd r(6);
    r << p - x, axis - a;
    if (r.norm() < 1e-10) break;
    const Eigen::MatrixXd A = J.transpose() * J + 1e-4 * Eigen::MatrixXd::Identity(m.dofs(), m.dofs());
    q += A.ldlt().solve(J.transpose() * r);
    for (int d = 0; d < m.dofs(); ++d)  // projected: stay 0.1 rad inside the limits
      q[d] = std::clamp(q[d], pb.lower[d] + 0.1, pb.upper[d] - 0.1);
  }
  return q;
}

// Smallest clearance beyond ε of q over spheres vs obstacles and self pairs (m).
inline double iiwa_start_slack(const planner::PouringProblem& pb, const Eigen::VectorXd& q) {
  planner::RobotData data(pb.robot);
  planner::forward_kinematics(pb.robot, data, q);
  std::vector<Eigen::Vector3d> x;
  for (const auto& s : pb.spheres.spheres) x.push_back(data.link_pose[s.link] * s.centre);
  double slack = 1e9;
  for (std::size_t k = 0; k < x.size(); ++k)
    slack = std::min(slack, pb.field->distance(x[k]) - pb.spheres.spheres[k].radius - pb.safety_margin);
  for (const auto& [a, b] : pb.spheres.self_pairs)
    slack = std::min(slack, (x[a] - x[b]).norm() - pb.spheres.spheres[a].radius -
                                pb.spheres.spheres[b].radius - pb.safety_margin);
  return slack;
}

// Every pair of spheres except: links at most two joints apart (on the iiwa the spheres of
// links 5 and 7 overlap for every q_6: they touch by construction), container vs tip.
inline void iiwa_self_pairs(planner::PouringProblem& pb) {
  const auto& m = pb.robot;
  auto parent = [&](int l) {
    return m.links[l].parent_joint < 0 ? -1 : m.joints[m.links[l].parent_joint].parent_link;
  };
  auto adjacent = [&](int a, int b) {
    for (int x : {a, b}) {
      const int y = x == a ? b : a;
      const int p1 = parent(x);
      if (p1 == y || (p1 >= 0 && parent(p1) == y)) return true;
    }
    return false;
  };
  const auto& s = pb.spheres.spheres;
  pb.spheres.self_pairs.clear();
  for (int a = 0; a < static_cast<int>(s.size()); ++a)
    for (int b = a + 1; b < static_cast<int>(s.size()); ++b) {
      if (s[a].link == s[b].link || adjacent(s[a].link, s[b].link)) continue;
      if ((s[a].container && s[b].link == m.tip_link) || (s[b].container && s[a].link == m.tip_link))
        continue;
      pb.spheres.self_pairs.push_back({a, b});
    }
}

inline planner::PouringProblem iiwa_bottle_glass_problem() {
  planner::PouringProblem pb;
  io::UrdfOptions uo;
  uo.tip_link = "iiwa_link_7";
  std::vector<std::string> warnings;  // unresolved visual meshes: irrelevant here
  pb.robot = io::load_urdf(iiwa_urdf(), uo, &warnings);
  // Robot spheres: the URDF's sphere collision shapes.
  for (int l = 0; l < static_cast<int>(pb.robot.links.size()); ++l)
    for (const auto& c : pb.robot.links[l].collision)
      if (c.kind == planner::CollisionShape::Kind::Sphere)
        pb.spheres.spheres.push_back({l, c.origin.translation(), c.size.x(), false});
  // The grasp: container z = link 7's x, centre 15 cm out along link 7's z.
  pb.tip_T_container = Eigen::Translation3d(0, 0, 0.15) *
                       Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY());
  pb.source_opening = Eigen::Vector3d(0, 0, 0.123);
  for (const auto& [z, r] : std::vector<std::pair<double, double>>{
           {-0.085, 0.037}, {-0.03, 0.037}, {0.025, 0.037}, {0.08, 0.022}})
    pb.spheres.spheres.push_back(
        {pb.robot.tip_link, pb.tip_T_container * Eigen::Vector3d(0, 0, z), r, true});
  iiwa_self_pairs(pb);
  auto field = std::make_shared<PrimitiveField>();
  field->add_box({0.3, -0.6, -0.05}, {1.1, 0.6, 0.0});
  field->add_cylinder({0.6, -0.3, 0.0}, 0.035, 0.10);
  pb.field = field;
  pb.target_opening = Eigen::Vector3d(0.6, -0.3, 0.16);
  pb.duration = 15.0;
  pb.dt = 0.01;
  pb.phase1_duration = 6.0;
  pb.safety_margin = 0.01;
  pb.fill_limits_from_robot();
  // q_1: the bottle upright, 30 cm above the table, in front of the robot: the first of a
  // fixed list of IK seeds whose solution is exact, within limits and 2 cm clear.
  const Eigen::Vector3d start(0.55, 0.25, 0.30);
  for (const double s6 : {1.2, -1.2, 0.6, -0.6})
    for (const double s4 : {-1.2, 1.2}) {
      Eigen::VectorXd q0(7);
      q0 << 0.4, 0.6, 0.0, s4, 0.0, s6, 0.0;
      const Eigen::VectorXd q = iiwa_ik(pb, q0, start, Eigen::Vector3d::UnitZ());
      planner::RobotData data(pb.robot);
      planner::forward_kinematics(pb.robot, data, q);
      const Eigen::Isometry3d T = data.link_pose[pb.robot.tip_link] * pb.tip_T_container;
      if ((T.translation() - start).norm() < 1e-6 && T.linear().col(2).z() > 1 - 1e-9 &&
          iiwa_start_slack(pb, q) > 0.02) {
        pb.q1 = q;
        return pb;
      }
    }
  fail("iiwa_bottle_glass_problem: no IK seed gave a clear, upright start");
}

}  // namespace decant::testing
