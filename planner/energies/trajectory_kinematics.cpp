#include "planner/energies/trajectory_kinematics.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>

#include "kernels/error.h"

namespace decant::planner {

namespace {
constexpr int kBlocks = 64;  // fixed partition of rows: scratch per block, no allocation
}

TrajectoryKinematics::TrajectoryKinematics(const PouringProblem& problem)
    : problem_(problem),
      n_(problem.steps()),
      d_(problem.dofs()),
      s_(static_cast<int>(problem.spheres.spheres.size())) {
  q_.setZero(n_, d_);
  centre_.assign(static_cast<std::size_t>(n_) * s_, Eigen::Vector3d::Zero());
  sphere_jac_.assign(static_cast<std::size_t>(n_) * s_ * 3 * d_, 0.0);
  opening_.assign(n_, Eigen::Vector3d::Zero());
  opening_jac_.assign(static_cast<std::size_t>(n_) * 3 * d_, 0.0);
  axis_.assign(n_, Eigen::Vector3d::Zero());
  axis_jac_.assign(static_cast<std::size_t>(n_) * 3 * d_, 0.0);
  const int blocks = std::min(kBlocks, n_);
  rows_per_block_ = (n_ + blocks - 1) / blocks;
  data_.reserve(blocks);
  for (int b = 0; b < blocks; ++b) {
    data_.emplace_back(problem.robot);
    qrow_.emplace_back(Eigen::VectorXd::Zero(d_));
    angular_.emplace_back(Eigen::Matrix3Xd::Zero(3, d_));
  }
}

bool TrajectoryKinematics::compute(const Eigen::MatrixXd& q) {
  if (q.rows() != n_ || q.cols() != d_)
    fail("trajectory kinematics: trajectory is ", q.rows(), " x ", q.cols(), "; expected N x D = ",
         n_, " x ", d_);
  if (valid_ && q == q_) return false;
  q_ = q;
  valid_ = false;
  const int blocks = static_cast<int>(data_.size());
  tbb::parallel_for(tbb::blocked_range<int>(0, blocks, 1), [&](const tbb::blocked_range<int>& r) {
    for (int b = r.begin(); b < r.end(); ++b) {
      const int end = std::min(n_, (b + 1) * rows_per_block_);
      for (int i = b * rows_per_block_; i < end; ++i) compute_row(i, b);
    }
  });
  valid_ = true;
  return true;
}

void TrajectoryKinematics::compute_row(int i, int block) {
  const RobotModel& robot = problem_.robot;
  RobotData& data = data_[block];
  Eigen::VectorXd& qi = qrow_[block];
  qi = q_.row(i).transpose();
  forward_kinematics(robot, data, qi);
  for (int k = 0; k < s_; ++k) {
    const CollisionSphere& s = problem_.spheres.spheres[k];
    const Eigen::Vector3d x = data.link_pose[s.link] * s.centre;
    centre_[idx(i, k)] = x;
    Eigen::Map<Eigen::Matrix3Xd> J(sphere_jac_.data() + 3 * d_ * idx(i, k), 3, d_);
    point_jacobian(robot, data, s.link, x, J);
  }
  const int tip = robot.tip_link;
  const Eigen::Isometry3d world_T_container = data.link_pose[tip] * problem_.tip_T_container;
  const Eigen::Vector3d c = world_T_container * problem_.source_opening;
  const Eigen::Vector3d a = world_T_container.linear() * problem_.source_axis();
  opening_[i] = c;
  axis_[i] = a;
  Eigen::Map<Eigen::Matrix3Xd> Jc(opening_jac_.data() + 3 * d_ * i, 3, d_);
  point_jacobian(robot, data, tip, c, Jc);
  Eigen::Matrix3Xd& W = angular_[block];
  angular_jacobian(robot, data, tip, W);
  Eigen::Map<Eigen::Matrix3Xd> Ja(axis_jac_.data() + 3 * d_ * i, 3, d_);
  for (int d = 0; d < d_; ++d) Ja.col(d) = W.col(d).cross(a);
}

}  // namespace decant::planner
