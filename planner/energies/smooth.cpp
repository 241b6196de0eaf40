#include "planner/energies/smooth.h"

namespace decant::planner {

double SmoothEnergy::evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const {
  const Eigen::MatrixXd& q = kin.q();
  const int n = static_cast<int>(q.rows());
  double e = 0.0;
  for (int i = 0; i + 1 < n; ++i) e += (q.row(i + 1) - q.row(i)).squaredNorm();
  if (grad) {
    // N*D ≈ 10^4 flops: serial is faster than spawning tasks.
    Eigen::MatrixXd& g = *grad;
    for (int j = 0; j < q.cols(); ++j)
      for (int i = 0; i + 1 < n; ++i) {
        const double diff = weight_ * (q(i + 1, j) - q(i, j));
        g(i, j) -= diff;
        g(i + 1, j) += diff;
      }
  }
  return 0.5 * weight_ * e;
}

}  // namespace decant::planner
