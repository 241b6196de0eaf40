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
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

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

// The shape of the per-row terms (c_dir, c_tilt, c_hold, c_spill: pouring.h, tilt.h): a
// weight and Σ_{i=first}^{last} f(i), f evaluated in parallel over rows (f may add its
// gradient into its own row), the per-row partials added in row order (deterministic).
class RowSumEnergy : public Energy {
 public:
  RowSumEnergy(std::string name, double weight) : Energy(std::move(name)), weight_(weight) {}
  double weight() const { return weight_; }

 protected:
  template <class F>
  double row_sum(int first, int last, F&& f) const {
    if (last < first) return 0.0;
    partial_.assign(static_cast<std::size_t>(last - first + 1), 0.0);
    tbb::parallel_for(tbb::blocked_range<int>(first, last + 1, 32), [&](const tbb::blocked_range<int>& r) {
      for (int i = r.begin(); i < r.end(); ++i) partial_[static_cast<std::size_t>(i - first)] = f(i);
    });
    return detail::ordered_sum(partial_);
  }
  double weight_;

 private:
  mutable std::vector<double> partial_;  // scratch: one evaluation at a time (see @file)
};

}  // namespace decant::planner
