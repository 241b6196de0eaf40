// @file smooth.h
// @brief c_smooth = ½ Σ_i ‖q_{i+1} − q_i‖² (paper §3.2), q_1 fixed (Dirichlet).
#pragma once

#include "planner/energies/energy.h"

namespace decant::planner {

class SmoothEnergy final : public Energy {
 public:
  explicit SmoothEnergy(double weight = 1.0) : Energy("smooth"), weight_(weight) {}
  // weight · ½ Σ_{i=0}^{N-2} ‖q_{i+1} − q_i‖²; ∂/∂q_i = weight·(2q_i − q_{i−1} − q_{i+1}).
  double evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const override;

 private:
  double weight_;
};

}  // namespace decant::planner
