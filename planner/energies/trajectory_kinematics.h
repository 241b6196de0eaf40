// @file trajectory_kinematics.h
// @brief Forward kinematics of every row of a trajectory, shared by all energies.
//
// One evaluation of the objective needs, at every row i: the world centre x_ik of every
// collision sphere and, if the problem has a field, its distance d(x_ik); the source
// opening centre c(q_i) = T_Od(q_i)·c_Od with its Jacobian; the container axis
// a(q_i) = R_Od(q_i)·z with da/dq (column d = ω_d × a, ω_d the d-th column of the tip's
// angular Jacobian). Sphere Jacobians are not stored: only the few spheres near an
// obstacle need one, and J_ik column d is axis_d × (x_ik − origin_d) from the chain
// joints' world axes and origins, which are stored per row (add_sphere_jacobian_t).
// The container pose T_Od(q_i) itself is stored too (c_guide* works in the container frame).
// compute() fills everything in parallel over a fixed partition of the rows into blocks
// (oneTBB), so the result does not depend on the thread count. Storage is sized once by
// the constructor; compute() allocates nothing.
//
// Distances are exact only where they matter. c_obs and the clearance constraints use
// d(x_ik) only where d < r_k + ε (+ 1 mm of constraint tightening, constraints.h). Inside
// a block the rows are visited in order, and a sphere's distance at the last exact query
// (the anchor) bounds it from below at the next rows (DistanceField::lower_bound); while
// that bound exceeds r_k + ε + kExactBand the bound is stored instead of querying the
// field. So distance(i, k) is exact wherever it is below r_k + ε + kExactBand and a lower
// bound above that threshold elsewhere: every energy and constraint value is the same as
// with exact queries, and a reported clearance slack is never larger than the true one.
#pragma once

#include <Eigen/Core>

#include <vector>

#include "planner/problem.h"

namespace decant::planner {

class TrajectoryKinematics {
 public:
  // Keeps a reference to `problem` (it must outlive this object).
  explicit TrajectoryKinematics(const PouringProblem& problem);

  // Computes everything for q (N × D). Returns false (and does nothing) if q equals the
  // trajectory of the previous call bit for bit.
  bool compute(const Eigen::MatrixXd& q);

  const PouringProblem& problem() const { return problem_; }
  const Eigen::MatrixXd& q() const { return q_; }  // the trajectory last computed
  int steps() const { return n_; }
  int dofs() const { return d_; }
  int spheres() const { return s_; }

  const Eigen::Vector3d& centre(int i, int k) const { return centre_[idx(i, k)]; }
  // False for a sphere on a link that no chain joint moves (e.g. the base): its clearance
  // from the static obstacles is the scene's, not the trajectory's, so c_obs and the
  // clearance constraint leave it out (a robot base may stand on the table).
  bool sphere_moves(int k) const { return !sphere_dofs_[k].empty(); }
  // d(x_ik) of problem().field (+inf without a field), without its gradient; exact below
  // r_k + ε + kExactBand, a lower bound above it (see @file).
  double distance(int i, int k) const { return distance_[idx(i, k)]; }
  static constexpr double kExactBand = 0.005;  // m
  // Field queries made by the last compute() that did work (for benchmarks).
  long field_queries() const;
  // out[d] += f · J_ik.col(d) for every dof d (J_ik = ∂x_ik/∂q_i, 3 × D): the gradient
  // contribution of a force f = ∂E/∂x_ik. `out` has D entries.
  void add_sphere_jacobian_t(int i, int k, const Eigen::Vector3d& f, double* out) const;
  // J_ik itself (allocates; for tests).
  Eigen::Matrix3Xd sphere_jacobian(int i, int k) const;
  // out[d] += Σ_t f_t · J_{y_t}.col(d) for forces f_t at points y_t attached to the tip
  // link (world), given as their sum F = Σ f_t and moment M = Σ y_t × f_t about the world
  // origin: column d of J_y is a_d × (y − o_d) (revolute) or a_d (prismatic), so the sum
  // is a_d · (M − o_d × F), resp. a_d · F. One wrench per row serves any number of
  // points (c_guide*: every particle leaving at that row). `out` has D entries.
  void add_tip_wrench_t(int i, const Eigen::Vector3d& F, const Eigen::Vector3d& M, double* out) const;
  // world <- source container at row i (T_Od(q_i)).
  const Eigen::Isometry3d& container_pose(int i) const { return container_pose_[i]; }
  const Eigen::Vector3d& opening(int i) const { return opening_[i]; }
  Eigen::Map<const Eigen::Matrix3Xd> opening_jacobian(int i) const {
    return {opening_jac_.data() + 3 * d_ * i, 3, d_};
  }
  const Eigen::Vector3d& axis(int i) const { return axis_[i]; }
  Eigen::Map<const Eigen::Matrix3Xd> axis_jacobian(int i) const {  // da/dq
    return {axis_jac_.data() + 3 * d_ * i, 3, d_};
  }

 private:
  std::size_t idx(int i, int k) const { return static_cast<std::size_t>(i) * s_ + k; }
  void compute_row(int i, int block);

  const PouringProblem& problem_;
  int n_, d_, s_;
  std::vector<std::vector<int>> sphere_dofs_;  // per sphere: chain dofs above its link
  bool valid_ = false;
  Eigen::MatrixXd q_;
  std::vector<Eigen::Vector3d> centre_;
  std::vector<double> distance_;
  std::vector<Eigen::Vector3d> joint_axis_, joint_origin_;  // per (row, dof), world
  std::vector<char> prismatic_;                              // per dof
  std::vector<Eigen::Isometry3d> container_pose_;
  std::vector<Eigen::Vector3d> opening_;
  std::vector<double> opening_jac_;
  std::vector<Eigen::Vector3d> axis_;
  std::vector<double> axis_jac_;
  // Per fixed block of rows: scratch that compute() reuses.
  std::vector<RobotData> data_;
  std::vector<Eigen::VectorXd> qrow_;
  std::vector<Eigen::Matrix3Xd> angular_;
  // Per (block, sphere): the anchor of the lower bound (point, exact distance there).
  std::vector<Eigen::Vector3d> anchor_;
  std::vector<double> anchor_distance_;
  std::vector<long> queries_;  // per block
  int rows_per_block_ = 1;
};

}  // namespace decant::planner
