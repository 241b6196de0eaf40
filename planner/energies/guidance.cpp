#include "planner/energies/guidance.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "kernels/error.h"

namespace decant::planner {

double distance_to_polyline(const std::vector<Eigen::Vector3d>& curve, const Eigen::Vector3d& c,
                            Eigen::Vector3d* closest) {
  DECANT_CHECK(!curve.empty(), "distance_to_polyline: empty curve");
  double best = (curve[0] - c).norm();
  Eigen::Vector3d best_y = curve[0];
  for (std::size_t k = 0; k + 1 < curve.size(); ++k) {
    const Eigen::Vector3d a = curve[k], ab = curve[k + 1] - a;
    const double len2 = ab.squaredNorm();
    const double u = len2 > 0 ? std::clamp((c - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    const Eigen::Vector3d y = a + u * ab;
    const double d = (c - y).norm();
    if (d < best) {
      best = d;
      best_y = y;
    }
  }
  if (closest) *closest = best_y;
  return best;
}

void GuidanceEnergy::add_term(std::size_t particle, int row, std::vector<Eigen::Vector3d> curve) {
  DECANT_CHECK(!curve.empty(), "guidance term of particle ", particle, " has an empty curve");
  DECANT_CHECK(row >= 0, "guidance term of particle ", particle, " starts at row ", row);
  std::lock_guard lock(mutex_);
  if (index_.size() <= particle) index_.resize(particle + 1, 0);
  if (index_[particle]) {
    terms_[index_[particle] - 1] = {particle, row, std::move(curve)};
  } else {
    terms_.push_back({particle, row, std::move(curve)});
    index_[particle] = terms_.size();
  }
}

void GuidanceEnergy::clear() {
  std::lock_guard lock(mutex_);
  terms_.clear();
  index_.clear();
}

std::size_t GuidanceEnergy::terms() const {
  std::lock_guard lock(mutex_);
  return terms_.size();
}

double GuidanceEnergy::evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const {
  std::lock_guard lock(mutex_);
  const PouringProblem& pb = kin.problem();
  const RobotModel& robot = pb.robot;
  const int D = kin.dofs();
  const Eigen::Vector3d& target = pb.target_opening;
  // Group terms by row: one forward kinematics per distinct row.
  std::map<int, std::vector<std::size_t>> by_row;
  for (std::size_t t = 0; t < terms_.size(); ++t) {
    DECANT_CHECK(terms_[t].row < kin.steps(), "guidance term of particle ", terms_[t].particle,
                 " starts at row ", terms_[t].row, " but the trajectory has ", kin.steps(), " rows");
    by_row[terms_[t].row].push_back(t);
  }
  std::vector<int> rows;
  for (const auto& [r, _] : by_row) rows.push_back(r);
  std::vector<double> partial(rows.size(), 0.0);
  std::vector<Eigen::VectorXd> row_grad(rows.size(), Eigen::VectorXd::Zero(D));
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rows.size(), 4), [&](const auto& r) {
    RobotData data(robot);
    Eigen::Matrix3Xd J(3, D);
    for (std::size_t k = r.begin(); k != r.end(); ++k) {
      const int row = rows[k];
      forward_kinematics(robot, data, kin.q().row(row).transpose());
      const Eigen::Isometry3d world_T_container = data.link_pose[robot.tip_link] * pb.tip_T_container;
      std::vector<Eigen::Vector3d> world;
      for (std::size_t t : by_row.at(row)) {
        const Term& term = terms_[t];
        world.resize(term.curve.size());
        for (std::size_t m = 0; m < world.size(); ++m) world[m] = world_T_container * term.curve[m];
        Eigen::Vector3d y;
        const double d = distance_to_polyline(world, target, &y);
        partial[k] += d;  // terms of one row in insertion order: deterministic
        if (grad && d > 1e-12) {
          point_jacobian(robot, data, robot.tip_link, y, J);
          row_grad[k] += -J.transpose() * ((target - y) / d);
        }
      }
    }
  });
  double value = 0.0;
  for (std::size_t k = 0; k < rows.size(); ++k) {
    value += partial[k];
    if (grad) grad->row(rows[k]) += weight_ * row_grad[k].transpose();
  }
  return weight_ * value;
}

}  // namespace decant::planner
