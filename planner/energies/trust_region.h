// @file trust_region.h
// @brief A proximal term that keeps a refinement iteration near the trajectory whose
//        simulation it learned from: c_trust = w/2 · Σ_i ‖q_i − q^ref_i‖².
//
// Why (not in the paper): c_guide* (eq. 3) holds each particle's free-flight curve rigidly
// attached to the container at the row its flight starts. That model of the liquid is good
// only near the trajectory that was simulated: far from it the liquid leaves at other rows
// and other speeds, or not at all. Without a bound on the step, the optimizer moves the
// container a long way (measured on tests/data/scenes/small_pour.json: ‖ΔQ‖ ≈ 0.9 rad RMS
// per iteration, the fraction in the target jumping 47% → 5% → 1% → 85%), untilting it so
// far that nothing pours. A proximal term is the standard trust region of such sequential
// model-based schemes; w = 0 gives the paper's objective.
#pragma once

#include <Eigen/Core>

#include "planner/energies/energy.h"

namespace decant::planner {

class TrustRegionEnergy final : public Energy {
 public:
  TrustRegionEnergy(Eigen::MatrixXd reference, double weight)
      : Energy("trust"), reference_(std::move(reference)), weight_(weight) {}
  // w/2 Σ_i ‖q_i − q^ref_i‖²; ∂/∂q_i = w (q_i − q^ref_i).
  double evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const override;

 private:
  Eigen::MatrixXd reference_;
  double weight_;
};

}  // namespace decant::planner
