// @file obstacle.h
// @brief c_obs (paper §3.2): static obstacles through the distance field, self-collision
//        through sphere pairs, with the safety margin ε and the velocity weighting ‖ẋ‖.
//
//   static: Σ_{i=1}^{N-1} Σ_k max(ε + r_k − d(x_ik), 0) · ‖ẋ_ik‖_δ   (k: spheres the chain
//           moves; a base sphere's clearance is the scene's: TrajectoryKinematics::sphere_moves)
//   self:   Σ_{i=1}^{N-1} Σ_{(a,b)∈pairs} max(ε + r_a + r_b − ‖x_ia − x_ib‖, 0) · (‖ẋ_ia‖_δ + ‖ẋ_ib‖_δ)
//
// ẋ_ik = (x_ik − x_{i−1,k})/Δt (backward difference; its dependence on row i−1 is
// differentiated too), ‖v‖_δ = sqrt(‖v‖² + δ²) with δ = problem.speed_floor, which makes
// the term differentiable where a sphere is at rest (‖v‖ is not at v = 0) and leaves a
// resting sphere in collision a small cost δ·h instead of none (CHOMP's weighting
// ignores it). Row 0 is q_1 (fixed) and carries no term. The hard clearance requirement
// is the constraint family in constraints.h; this is the paper's soft cost beside it.
#pragma once

#include <vector>

#include "planner/energies/energy.h"

namespace decant::planner {

class ObstacleEnergy final : public Energy {
 public:
  enum class Part { Static, Self };
  // Static needs problem.field (no field: the term is 0).
  ObstacleEnergy(Part part, double weight = 1.0);
  double evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const override;

 private:
  Part part_;
  double weight_;
  // Scratch: per row value; per (row, sphere) ∂/∂x_ik from row i's terms (own) and from
  // row i's terms with respect to x_{i−1,k} (prev).
  mutable std::vector<double> partial_;
  mutable std::vector<Eigen::Vector3d> own_, prev_;
  mutable std::vector<char> active_;
};

}  // namespace decant::planner
