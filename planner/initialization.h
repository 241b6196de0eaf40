// @file initialization.h
// @brief Algorithm 1, lines 1–2 (paper §4.1): the two-pass initialization.
//
//   pass 1: Q_C1 = argmin c_obs + c_smooth + c_orient(q_P) + Σ_{i≤P} c_dir(q_i) + c_hint,
//           w = problem.hint_weight_pass1 (1e3), from q_i = q_1 for every i;
//   pass 2: Q_C2 = the same with w = problem.hint_weight_pass2 (0.1), from Q_C1.
// Both subject to the hard limits and clearances of optimizer.h.
//
// Pass 1 should bring the source opening centre within problem.reach_tolerance of the
// hint target problem.hint_target() at row P: c_Os0 itself, or the admissible point
// above it (planner/hint_target.h). If it ends farther than problem.reach_limit (the
// target is out of reach) or pass 1 ends infeasible, the result is infeasible with a
// sentence saying why, and pass 2 is not run. Between the two, the miss is recorded in
// reach_warning and pass 2 runs (the simulation-guided refinement takes over).
//
// The planning loop (issue 7) builds its optimizer the same way, with
// add_initialization_energies(..., include_hint = false) plus its c_guide*.
#pragma once

#include <functional>
#include <string>

#include "planner/optimizer.h"
#include "planner/problem.h"
#include "planner/trajectory.h"

namespace decant::planner {

// Adds obs_static, obs_self, smooth, orient, dir (weights from problem.weights), spill if
// its weight is > 0, and, if hint_weight > 0, hint with that weight and hold (if its
// weight is > 0; energies/tilt.h). The refinement passes hint_weight = 0.
void add_initialization_energies(TrajectoryOptimizer& opt, const PouringProblem& problem,
                                 double hint_weight);
// Adds tilt (the phase-2 schedule of energies/tilt.h) if its weight is > 0: in pass 2 and
// the refinement, not in pass 1. Why: pass 1 starts from q_i = q_1, where the schedule's
// error is large on every phase-2 row; with it, pass 1 on the bundled bottle stopped on
// ftol 52 mm from the hint target (204 evaluations) instead of within the 1 cm tolerance.
void add_phase2_energies(TrajectoryOptimizer& opt, const PouringProblem& problem);

// What the source container does at row P of a trajectory.
struct PhaseEndReport {
  double opening_distance = 0.0;  // ‖c(q_P) − c_Os0‖ (m)
  double hint_distance = 0.0;     // ‖c(q_P) − hint_target()‖ (m): what reach_tolerance bounds
  double horizontal_offset = 0.0; // ‖(c(q_P) − c_Os0)_xy‖ (m): how far off the target's axis
  double height = 0.0;            // (c(q_P) − c_Os0)_z (m): above the target's rim plane
  double axis_tilt_deg = 0.0;     // angle between the container axis and the horizontal plane
};
PhaseEndReport phase_end(TrajectoryKinematics& kin, const Eigen::MatrixXd& q);

struct InitializationResult {
  Trajectory q_c1, q_c2;       // q_c2 is empty if pass 2 did not run
  SolveRecord pass1, pass2;
  PhaseEndReport pass1_end, pass2_end;
  bool pass2_run = false;
  bool feasible = false;       // both passes feasible and pass 1 reached the target
  std::string infeasible;      // why not
  std::string reach_warning;   // pass 1 ended between reach_tolerance and reach_limit
  double seconds = 0.0;        // both passes
};

// `cancelled` (optional) is polled before every objective evaluation of both passes
// (TrajectoryOptimizer::set_cancel): decant::Cancelled is thrown when it returns true.
InitializationResult initialize(const PouringProblem& problem, const std::function<bool()>& cancelled = {});

}  // namespace decant::planner
