#include "planner/energies/trust_region.h"

#include "kernels/error.h"
#include "planner/energies/trajectory_kinematics.h"

namespace decant::planner {

double TrustRegionEnergy::evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const {
  const Eigen::MatrixXd& q = kin.q();
  DECANT_CHECK(q.rows() == reference_.rows() && q.cols() == reference_.cols(), "trust region: trajectory ",
               q.rows(), "x", q.cols(), " against a reference of ", reference_.rows(), "x", reference_.cols());
  const Eigen::MatrixXd d = q - reference_;
  if (grad) *grad += weight_ * d;
  return 0.5 * weight_ * d.squaredNorm();
}

}  // namespace decant::planner
