// @file pouring.h
// @brief The initial c_fluid of the paper (§4.1, eq. 2): c_orient(q_P) + Σ_{i≤P} c_dir(q_i)
//        + c_hint, with P = round(T_P1/Δt) (a row index, see problem.h).
//
// a(q) = R_Od(q)·z is the container axis, c(q) = T_Od(q)·c_Od the source opening centre,
// Z = (0,0,1) = −gravity, c_Os0 the target opening centre:
//   c_orient = (Zᵀ a(q_P) − cos θ_P)²               the axis is at tilt θ_P at P: the
//                                                   paper's horizontal for θ_P = π/2
//                                                   (problem.pour_tilt, energies/tilt.h)
//   c_dir    = Σ_{i=1}^{P} ((c_Os0 − c(q_i)) ×₂ a(q_i))²   ×₂: 2-D cross of the x,y parts
//   c_hint   = w ‖h_Os0 − c(q_P)‖²                   w = 1e3 in pass 1, 0.1 in pass 2
// h_Os0 = problem.hint_target() = c_Os0 + h·Z: the paper's c_Os0 raised to where a
// horizontal container keeps its hard clearance (planner/hint_target.h; h = 0: c_Os0).
// Gradients through the opening Jacobian dc/dq and da/dq (trajectory_kinematics.h).
#pragma once

#include <vector>

#include "planner/energies/energy.h"

namespace decant::planner {

class OrientEnergy final : public Energy {
 public:
  explicit OrientEnergy(double weight = 1.0) : Energy("orient"), weight_(weight) {}
  double evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const override;

 private:
  double weight_;
};

class DirectionEnergy final : public RowSumEnergy {
 public:
  explicit DirectionEnergy(double weight = 1.0) : RowSumEnergy("dir", weight) {}
  double evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const override;
};

class HintEnergy final : public Energy {
 public:
  explicit HintEnergy(double w) : Energy("hint"), w_(w) {}
  double weight() const { return w_; }
  void set_weight(double w) { w_ = w; }
  double evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const override;

 private:
  double w_;
};

}  // namespace decant::planner
