// @file trust_region.h
// @brief A proximal term that keeps a refinement iteration near the trajectory whose
//        simulation it learned from: c_trust = w/2 · (1/N) Σ_i ‖q_i − q^ref_i‖²
//        = w/2 · ‖Q − Q^ref‖², the RMS distance of planning_loop.h squared.
//
// Why (not in the paper): c_guide* (eq. 3) holds each particle's free-flight curve rigidly
// attached to the container at the row its flight starts. That model of the liquid is good
// only near the trajectory that was simulated: far from it the liquid leaves at other rows
// and other speeds, or not at all. Without a bound on the step, the optimizer moves the
// container a long way (measured on tests/data/scenes/small_pour.json: ‖ΔQ‖ ≈ 0.9 rad RMS
// per iteration, the fraction in the target jumping 47% → 5% → 1% → 85%), untilting it so
// far that nothing pours. A proximal term is the standard trust region of such sequential
// model-based schemes; w = 0 gives the paper's objective.
//
// Why a mean over the N rows, not a sum: the step it bounds is measured by ‖ΔQ‖, the RMS
// over rows (the loop's stop_epsilon, plan.json's delta_q), and the term it is balanced
// against, c_guide*, is a mean over particles whose pull per radian does not grow with N.
// A sum made the same w a trust region 1501/121 ≈ 12× tighter on a 15 s trajectory than
// on small_pour's 1.2 s one, and changed it whenever Δt or T changed. The scenes' weights
// were rescaled by N (100 → 100·N), which leaves w/N and so every value bitwise as before.
#pragma once

#include <Eigen/Core>

#include "planner/energies/energy.h"

namespace decant::planner {

class TrustRegionEnergy final : public Energy {
 public:
  // `weight` w (1/rad²); the reference's row count is N.
  TrustRegionEnergy(Eigen::MatrixXd reference, double weight);
  // w/2 · (1/N) Σ_i ‖q_i − q^ref_i‖²; ∂/∂q_i = (w/N) (q_i − q^ref_i).
  double evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const override;

 private:
  Eigen::MatrixXd reference_;
  double row_weight_;  // w/N
};

}  // namespace decant::planner
