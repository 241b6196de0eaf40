// @file energy.h
// @brief The terms of E(Q_C) (paper §3.2, §4.1) as small classes with a value and an exact
//        gradient over the whole trajectory.
//
// An Energy reads the trajectory and its kinematics from a TrajectoryKinematics that the
// caller has computed (one forward-kinematics sweep serves every term), returns its value
// and, if asked, adds ∂E/∂Q (N × D) into `grad`. Row 0 (q_1, fixed) may receive a
// gradient; the optimizer drops it. Values are sums of per-row partials computed in
// parallel over rows (oneTBB) and added in row order afterwards, so a value does not
// depend on the number of threads. Gradients are written row by row with no two tasks
// touching the same row. Scratch is held by the energy and sized on first use: one
// evaluation at a time per Energy object.
//
// @code
//   TrajectoryKinematics kin(problem);
//   kin.compute(q);                                  // N x D
//   SmoothEnergy smooth(1.0);
//   Eigen::MatrixXd g = Eigen::MatrixXd::Zero(q.rows(), q.cols());
//   double e = smooth.evaluate(kin, &g);
// @endcode
#pragma once

#include <Eigen/Core>

#include <string>
#include <utility>
#include <vector>

#include "planner/energies/trajectory_kinematics.h"

namespace decant::planner {

class Energy {
 public:
  explicit Energy(std::string name) : name_(std::move(name)) {}
  virtual ~Energy() = default;
  Energy(const Energy&) = delete;
  Energy& operator=(const Energy&) = delete;

  const std::string& name() const { return name_; }
  // E(Q) for kin.q(). If grad is not null (N x D) ∂E/∂Q is added into it.
  virtual double evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const = 0;

 private:
  std::string name_;
};

namespace detail {
// Σ partials in index order (deterministic).
inline double ordered_sum(const std::vector<double>& partials) {
  double s = 0.0;
  for (double v : partials) s += v;
  return s;
}
}  // namespace detail

}  // namespace decant::planner
