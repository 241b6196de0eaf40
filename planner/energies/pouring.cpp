#include "planner/energies/pouring.h"

#include <cmath>

namespace decant::planner {

double OrientEnergy::evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const {
  const int p = kin.problem().phase_steps();
  // The paper's (Zᵀa)² for pour_tilt = π/2 exactly (std::cos gives 6e-17 there).
  const double tilt = kin.problem().pour_tilt;
  const double e = kin.axis(p).z() - (tilt == 1.5707963267948966 ? 0.0 : std::cos(tilt));
  if (grad) grad->row(p) += (2.0 * weight_ * e) * kin.axis_jacobian(p).row(2);
  return weight_ * e * e;
}

double DirectionEnergy::evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const {
  const PouringProblem& pb = kin.problem();
  const Eigen::Vector3d target = pb.target_opening;
  // Rows 1..P (row 0 is fixed and contributes a constant).
  return row_sum(1, pb.phase_steps(), [&](int i) {
    const Eigen::Vector3d dl = target - kin.opening(i);
    const Eigen::Vector3d& a = kin.axis(i);
    const double cr = dl.x() * a.y() - dl.y() * a.x();
    if (grad) {
      const auto Jc = kin.opening_jacobian(i);  // d(dl)/dq = −Jc
      const auto Ja = kin.axis_jacobian(i);
      grad->row(i) += (2.0 * weight_ * cr) *
                      (-Jc.row(0) * a.y() + dl.x() * Ja.row(1) + Jc.row(1) * a.x() - dl.y() * Ja.row(0));
    }
    return weight_ * cr * cr;
  });
}

double HintEnergy::evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const {
  const PouringProblem& pb = kin.problem();
  const int p = pb.phase_steps();
  const Eigen::Vector3d dl = pb.hint_target() - kin.opening(p);
  if (grad) grad->row(p) += (-2.0 * w_) * (kin.opening_jacobian(p).transpose() * dl).transpose();
  return w_ * dl.squaredNorm();
}

}  // namespace decant::planner
