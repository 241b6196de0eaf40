#include "planner/energies/trust_region.h"

#include "kernels/error.h"
#include "planner/energies/trajectory_kinematics.h"

namespace decant::planner {

TrustRegionEnergy::TrustRegionEnergy(Eigen::MatrixXd reference, double weight)
    : Energy("trust"), reference_(std::move(reference)) {
  DECANT_CHECK(reference_.rows() > 0, "trust region: an empty reference trajectory");
  // w/N once, then the per-row weight exactly as the summed form used it: with a scene's
  // w = 100·N this is exactly 100 (N and 100·N are exact, the quotient is correctly rounded).
  row_weight_ = weight / static_cast<double>(reference_.rows());
}

double TrustRegionEnergy::evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const {
  const Eigen::MatrixXd& q = kin.q();
  DECANT_CHECK(q.rows() == reference_.rows() && q.cols() == reference_.cols(), "trust region: trajectory ",
               q.rows(), "x", q.cols(), " against a reference of ", reference_.rows(), "x", reference_.cols());
  const Eigen::MatrixXd d = q - reference_;
  if (grad) *grad += row_weight_ * d;
  return 0.5 * row_weight_ * d.squaredNorm();
}

}  // namespace decant::planner
