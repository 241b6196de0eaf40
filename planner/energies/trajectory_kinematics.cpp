#include "planner/energies/trajectory_kinematics.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <limits>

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
  distance_.assign(static_cast<std::size_t>(n_) * s_, std::numeric_limits<double>::infinity());
  joint_axis_.assign(static_cast<std::size_t>(n_) * d_, Eigen::Vector3d::Zero());
  joint_origin_.assign(static_cast<std::size_t>(n_) * d_, Eigen::Vector3d::Zero());
  const RobotModel& robot = problem.robot;
  for (int d = 0; d < d_; ++d)
    prismatic_.push_back(robot.joints[robot.chain_joints[d]].type == JointType::Prismatic);
  for (const CollisionSphere& sp : problem.spheres.spheres) {
    std::vector<int> dofs;
    for (int l = sp.link; l >= 0 && robot.links[l].parent_joint >= 0;) {
      const Joint& j = robot.joints[robot.links[l].parent_joint];
      if (j.dof >= 0) dofs.push_back(j.dof);
      l = j.parent_link;
    }
    sphere_dofs_.push_back(std::move(dofs));
  }
  // Spheres on links that no chain joint moves (e.g. the base) have one centre and one
  // distance for every row: computed here once, never in compute().
  if (problem.field) {
    RobotData data(robot);
    forward_kinematics(robot, data, problem.q1.size() == d_ ? problem.q1 : Eigen::VectorXd::Zero(d_));
    for (int k = 0; k < s_; ++k)
      if (sphere_dofs_[k].empty()) {
        const CollisionSphere& sp = problem.spheres.spheres[k];
        const Eigen::Vector3d x = data.link_pose[sp.link] * sp.centre;
        const double d = problem.field->distance(x);
        for (int i = 0; i < n_; ++i) distance_[idx(i, k)] = d;
      }
  }
  container_pose_.assign(n_, Eigen::Isometry3d::Identity());
  opening_.assign(n_, Eigen::Vector3d::Zero());
  opening_jac_.assign(static_cast<std::size_t>(n_) * 3 * d_, 0.0);
  axis_.assign(n_, Eigen::Vector3d::Zero());
  axis_jac_.assign(static_cast<std::size_t>(n_) * 3 * d_, 0.0);
  const int blocks = std::min(kBlocks, n_);
  rows_per_block_ = (n_ + blocks - 1) / blocks;
  data_.reserve(blocks);
  anchor_.assign(static_cast<std::size_t>(blocks) * s_, Eigen::Vector3d::Zero());
  anchor_distance_.assign(static_cast<std::size_t>(blocks) * s_, 0.0);
  queries_.assign(blocks, 0);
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
  const DistanceField* field = problem_.field.get();
  const bool first_of_block = i == block * rows_per_block_;
  if (first_of_block) queries_[block] = 0;
  for (int k = 0; k < s_; ++k) {
    const CollisionSphere& s = problem_.spheres.spheres[k];
    const Eigen::Vector3d x = data.link_pose[s.link] * s.centre;
    centre_[idx(i, k)] = x;
    if (!field || sphere_dofs_[k].empty()) continue;
    // The anchor's lower bound (see the header) or an exact query that becomes the anchor.
    const std::size_t a = static_cast<std::size_t>(block) * s_ + k;
    if (!first_of_block) {
      const double bound = field->lower_bound(anchor_[a], anchor_distance_[a], x);
      if (bound > s.radius + problem_.safety_margin + kExactBand) {
        distance_[idx(i, k)] = bound;
        continue;
      }
    }
    const double d = field->distance(x);
    ++queries_[block];
    distance_[idx(i, k)] = d;
    anchor_[a] = x;
    anchor_distance_[a] = d;
  }
  for (int d = 0; d < d_; ++d) {
    const int j = robot.chain_joints[d];
    joint_axis_[static_cast<std::size_t>(i) * d_ + d] = data.joint_axis[j];
    joint_origin_[static_cast<std::size_t>(i) * d_ + d] = data.joint_origin[j];
  }
  const int tip = robot.tip_link;
  const Eigen::Isometry3d world_T_container = data.link_pose[tip] * problem_.tip_T_container;
  const Eigen::Vector3d c = world_T_container * problem_.source_opening;
  const Eigen::Vector3d a = world_T_container.linear() * problem_.source_axis();
  container_pose_[i] = world_T_container;
  opening_[i] = c;
  axis_[i] = a;
  Eigen::Map<Eigen::Matrix3Xd> Jc(opening_jac_.data() + 3 * d_ * i, 3, d_);
  point_jacobian(robot, data, tip, c, Jc);
  Eigen::Matrix3Xd& W = angular_[block];
  angular_jacobian(robot, data, tip, W);
  Eigen::Map<Eigen::Matrix3Xd> Ja(axis_jac_.data() + 3 * d_ * i, 3, d_);
  for (int d = 0; d < d_; ++d) Ja.col(d) = W.col(d).cross(a);
}

long TrajectoryKinematics::field_queries() const {
  long n = 0;
  for (long q : queries_) n += q;
  return n;
}

void TrajectoryKinematics::add_sphere_jacobian_t(int i, int k, const Eigen::Vector3d& f,
                                                 double* out) const {
  const Eigen::Vector3d& x = centre_[idx(i, k)];
  const std::size_t row = static_cast<std::size_t>(i) * d_;
  for (int d : sphere_dofs_[k]) {
    const Eigen::Vector3d& a = joint_axis_[row + d];
    out[d] += prismatic_[d] ? f.dot(a) : f.dot(a.cross(x - joint_origin_[row + d]));
  }
}

void TrajectoryKinematics::add_tip_wrench_t(int i, const Eigen::Vector3d& F, const Eigen::Vector3d& M,
                                            double* out) const {
  const std::size_t row = static_cast<std::size_t>(i) * d_;
  for (int d = 0; d < d_; ++d) {
    const Eigen::Vector3d& a = joint_axis_[row + d];
    out[d] += prismatic_[d] ? a.dot(F) : a.dot(M - joint_origin_[row + d].cross(F));
  }
}

Eigen::Matrix3Xd TrajectoryKinematics::sphere_jacobian(int i, int k) const {
  Eigen::Matrix3Xd J = Eigen::Matrix3Xd::Zero(3, d_);
  for (int c = 0; c < 3; ++c) {
    Eigen::VectorXd row = Eigen::VectorXd::Zero(d_);
    add_sphere_jacobian_t(i, k, Eigen::Vector3d::Unit(c), row.data());
    J.row(c) = row.transpose();
  }
  return J;
}

}  // namespace decant::planner
