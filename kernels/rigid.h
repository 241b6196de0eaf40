// @file rigid.h
// @brief Rigid poses of solids, their interpolation inside a step and the velocity field
// they induce (the moving-solid boundary condition).
//
// A solid's pose is given at the start of each user step (from robot kinematics, say).
// Inside a step [t0, t0 + dt] the pose moves with constant linear velocity v and constant
// angular velocity w: p(s) = p0 + s (p1 - p0), R(s) = exp(s dt [w]x) R0 (slerp), s in [0,1].
// The velocity of the solid material at world point x is v + w x (x - p(s)).
#pragma once

#include <Eigen/Geometry>

namespace decant::kernels {

// World-from-solid transform: x_world = rotation * x_solid + translation.
struct Pose {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d to_world(const Eigen::Vector3d& x) const { return rotation * x + translation; }
  Eigen::Vector3d to_local(const Eigen::Vector3d& x) const {
    return rotation.conjugate() * (x - translation);
  }

  // The same transform as an Eigen isometry (the planner's and the scene's type), and back.
  static Pose from_isometry(const Eigen::Isometry3d& T) {
    Pose p;
    p.rotation = Eigen::Quaterniond(T.rotation()).normalized();
    p.translation = T.translation();
    return p;
  }
  Eigen::Isometry3d isometry() const {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = rotation.toRotationMatrix();
    T.translation() = translation;
    return T;
  }
};

// The motion of a solid between two poses over one interval of length dt.
struct RigidMotion {
  Pose begin, end;
  double dt = 1.0;

  // Pose at fraction s in [0,1] of the interval (lerp + slerp, shortest arc).
  Pose at(double s) const {
    Pose p;
    p.translation = (1.0 - s) * begin.translation + s * end.translation;
    p.rotation = begin.rotation.slerp(s, end.rotation).normalized();
    return p;
  }
  Eigen::Vector3d linear_velocity() const { return (end.translation - begin.translation) / dt; }
  // Angular velocity (world frame, rad/s) of the shortest rotation from begin to end.
  Eigen::Vector3d angular_velocity() const {
    Eigen::Quaterniond q = end.rotation * begin.rotation.conjugate();
    if (q.w() < 0) q.coeffs() = -q.coeffs();  // shortest arc, as slerp takes
    Eigen::AngleAxisd aa(q);
    return aa.axis() * (aa.angle() / dt);
  }
  // Velocity of the solid's material at world point x, when the solid is at pose `at`.
  Eigen::Vector3d velocity_at(const Eigen::Vector3d& x, const Pose& at) const {
    return linear_velocity() + angular_velocity().cross(x - at.translation);
  }
};

}  // namespace decant::kernels
