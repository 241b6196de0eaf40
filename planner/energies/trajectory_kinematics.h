// @file trajectory_kinematics.h
// @brief Forward kinematics of every row of a trajectory, shared by all energies.
//
// One evaluation of the objective needs, at every row i: the world centre of every
// collision sphere and its 3×D point Jacobian, the source opening centre c(q_i) =
// T_Od(q_i)·c_Od with its Jacobian, and the container axis a(q_i) = R_Od(q_i)·z with
// da/dq (column d = ω_d × a, ω_d the d-th column of the tip's angular Jacobian).
// compute() fills them in parallel over rows (oneTBB), each row independently, so the
// result does not depend on the thread count. Storage is sized once by the constructor;
// compute() allocates nothing.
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
  Eigen::Map<const Eigen::Matrix3Xd> sphere_jacobian(int i, int k) const {
    return {sphere_jac_.data() + 3 * d_ * idx(i, k), 3, d_};
  }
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
  bool valid_ = false;
  Eigen::MatrixXd q_;
  std::vector<Eigen::Vector3d> centre_;
  std::vector<double> sphere_jac_;
  std::vector<Eigen::Vector3d> opening_;
  std::vector<double> opening_jac_;
  std::vector<Eigen::Vector3d> axis_;
  std::vector<double> axis_jac_;
  // Per fixed block of rows: scratch that compute() reuses.
  std::vector<RobotData> data_;
  std::vector<Eigen::VectorXd> qrow_;
  std::vector<Eigen::Matrix3Xd> angular_;
  int rows_per_block_ = 1;
};

}  // namespace decant::planner
