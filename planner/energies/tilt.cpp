#include "planner/energies/tilt.h"

#include <algorithm>
#include <cmath>

namespace decant::planner {

double TiltScheduleEnergy::scheduled_tilt(const PouringProblem& pb, int row) {
  const int p = pb.phase_steps(), m = pb.steps() - 1 - p;
  const double u = m > 0 ? std::clamp(static_cast<double>(row - p) / m, 0.0, 1.0) : 1.0;
  return pb.pour_tilt + (pb.end_tilt - pb.pour_tilt) * u;
}

double TiltScheduleEnergy::evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const {
  const PouringProblem& pb = kin.problem();
  const int p = pb.phase_steps(), n = kin.steps(), m = n - 1 - p;
  if (m <= 0) return 0.0;
  const double w = weight_ / m;
  return row_sum(p + 1, n - 1, [&](int i) {
    const double e = kin.axis(i).z() - std::cos(scheduled_tilt(pb, i));
    if (grad) grad->row(i) += (2.0 * w * e) * kin.axis_jacobian(i).row(2);
    return w * e * e;
  });
}

double HoldEnergy::evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const {
  const PouringProblem& pb = kin.problem();
  const int p = pb.phase_steps(), n = kin.steps(), m = n - 1 - p;
  if (m <= 0) return 0.0;
  const double w = weight_ / m;
  const Eigen::Vector3d h = pb.hint_target();
  return row_sum(p + 1, n - 1, [&](int i) {
    const Eigen::Vector3d dl = h - kin.opening(i);
    if (grad) grad->row(i) += (-2.0 * w) * (kin.opening_jacobian(i).transpose() * dl).transpose();
    return w * dl.squaredNorm();
  });
}

double SpillGuardEnergy::gate(double d, double r, double* slope) {
  const double x = (d - r) / r;
  if (x <= 0 || x >= 1) {
    if (slope) *slope = 0.0;
    return x <= 0 ? 0.0 : 1.0;
  }
  if (slope) *slope = 6.0 * x * (1.0 - x) / r;
  return x * x * (3.0 - 2.0 * x);
}

double SpillGuardEnergy::evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const {
  const PouringProblem& pb = kin.problem();
  const int p = pb.phase_steps();
  const double w = weight_ / p, cs = std::cos(pb.spill_tilt), r = pb.spill_radius;
  const Eigen::Vector3d target = pb.target_opening;
  return row_sum(1, p, [&](int i) {
    const double h = cs - kin.axis(i).z();  // > 0: tilted past the spill angle
    if (h <= 0) return 0.0;
    const Eigen::Vector2d off = (kin.opening(i) - target).head<2>();
    const double d = off.norm();
    double slope = 0.0;
    const double g = gate(d, r, &slope);
    if (grad) {
      // ∂/∂q [g h²] = h² g'(d) (off/d)ᵀ J_c,xy − 2 g h ∂a_z/∂q   (slope ≠ 0 only for d > r > 0)
      Eigen::RowVectorXd row = (-2.0 * w * g * h) * kin.axis_jacobian(i).row(2);
      if (slope != 0.0) row += (w * h * h * slope / d) * (off.transpose() * kin.opening_jacobian(i).topRows<2>());
      grad->row(i) += row;
    }
    return w * g * h * h;
  });
}

}  // namespace decant::planner
