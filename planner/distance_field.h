// @file distance_field.h
// @brief d(x): the unsigned distance to the static obstacles, for c_obs (paper §3.2).
//
// An interface so that energies can be tested against analytic fields; the production
// field is an OpenVDB grid built from the obstacle meshes (planner/vdb_distance_field.h).
#pragma once

#include <Eigen/Core>

namespace decant::planner {

class DistanceField {
 public:
  virtual ~DistanceField() = default;
  // Unsigned distance (m) from p to the nearest obstacle surface, >= 0. Beyond the field's
  // band it returns at least max_distance() with a zero gradient. If `gradient` is not
  // null it receives ∇d at p (unit length where d is smooth, zero where undefined).
  virtual double distance(const Eigen::Vector3d& p, Eigen::Vector3d* gradient = nullptr) const = 0;
  // The largest distance the field resolves; energies use margins far below it.
  virtual double max_distance() const = 0;
  // A lower bound on distance(p) from d_a = distance(a) at another point a, so that a
  // sphere far from every obstacle need not be queried at every row
  // (TrajectoryKinematics). The default holds for a true distance (1-Lipschitz).
  virtual double lower_bound(const Eigen::Vector3d& a, double d_a, const Eigen::Vector3d& p) const {
    return d_a - (p - a).norm();
  }
};

}  // namespace decant::planner
