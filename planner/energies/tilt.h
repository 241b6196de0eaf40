// @file tilt.h
// @brief Terms that keep a pour going and keep it from starting early (not in the paper;
//        every weight defaults to 0, the paper's objective).
//
// Tilt θ_i is the angle between the container axis a(q_i) and Z: cos θ_i = Zᵀa(q_i)
// (problem.h). P = phase_steps(), N = steps(), M = N − 1 − P phase-2 rows.
//
//   c_tilt  = w/M · Σ_{i=P+1}^{N-1} (Zᵀa(q_i) − cos θ*(i))²,
//             θ*(i) = θ_P + (θ_N − θ_P)·(i − P)/M      (problem.pour_tilt, end_tilt)
//   c_hold  = w/M · Σ_{i=P+1}^{N-1} ‖h_Os0 − c(q_i)‖²   (h_Os0 = problem.hint_target())
//   c_spill = w/P · Σ_{i=1}^{P} g(d_i) · max(0, cos θ_s − Zᵀa(q_i))²,
//             d_i = ‖(c(q_i) − c_Os0)_xy‖, g(d) = s((d − r)/r), s(x) = 3x² − 2x³ on [0, 1]
//             (0 below, 1 above: C¹), θ_s = problem.spill_tilt, r = problem.spill_radius.
//
// Why. The paper's phase 2 makes "small orientation perturbations only" after c_orient has
// made the axis horizontal at P. A horizontal container pours only what lies above its
// lower lip: the bundled bottle, half full, poured 0.1% into the glass in 15 s, and nothing
// in (3) sees liquid that stops pouring, so refinement iterations slowly untilted the cup
// scene (README, "The planning loop"). c_tilt makes phase 2 a continued turn, so liquid
// keeps leaving, from pass 2 on (initialization.h says why not in pass 1); c_hold is c_hint over phase 2
// (the opening stays over the target while it turns; initialization passes only, like
// c_hint — the refinement's c_guide* takes over). And since c_dir and c_hint shape the
// approach and the tilt together, a full cup crossed its spill angle (≈ 60°) on the way
// and poured beside the glass: c_spill keeps the tilt below the spill angle until the
// opening is within r of the target's axis. Means over rows (1/M, 1/P), so a weight does
// not depend on N. Gradients through da/dq and dc/dq (trajectory_kinematics.h).
#pragma once

#include <vector>

#include "planner/energies/energy.h"

namespace decant::planner {

class TiltScheduleEnergy final : public RowSumEnergy {
 public:
  explicit TiltScheduleEnergy(double weight) : RowSumEnergy("tilt", weight) {}
  double evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const override;
  // θ*(i) for a phase-2 row i (P < i < N).
  static double scheduled_tilt(const PouringProblem& problem, int row);
};

class HoldEnergy final : public RowSumEnergy {
 public:
  explicit HoldEnergy(double weight) : RowSumEnergy("hold", weight) {}
  double evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const override;
};

class SpillGuardEnergy final : public RowSumEnergy {
 public:
  explicit SpillGuardEnergy(double weight) : RowSumEnergy("spill", weight) {}
  double evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const override;
  // g(d) and dg/dd for radius r.
  static double gate(double d, double r, double* slope = nullptr);
};

}  // namespace decant::planner
