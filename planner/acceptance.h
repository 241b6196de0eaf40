// @file acceptance.h
// @brief The planning loop's acceptance rule for refinement steps (not in the paper; on
//        when the trust weight is > 0): which iterate the next step starts from, and with
//        what trust weight.
//
// Why: c_guide* models the liquid well only near the trajectory it was learnt from, so a
// refinement step can land less liquid than its start (bundled cup, no rule: 97.4% →
// 96.8% → 92.7%). As in a trust-region method a step is accepted only if its simulation
// does well enough; a rejected step is retried from the accepted iterate with the same
// streamlines and 4× the trust weight (a shorter step in the same model).
//
// "Well enough" has a tolerance τ (a fraction of the particles, /planner/accept_tolerance):
// a step is accepted if it lands at least best − τ, best being the most liquid in the
// target of any accepted iterate so far (Q_C2 included). With τ = 0 a one-particle loss
// rejected every step of the bundled cup (1 or 2 of 1,458 particles, ≈ the outcome's
// response to a near-zero step), so the loop never moved off Q_C2. The bar is measured
// from the best accepted iterate, not from the step's start, so accepted iterates cannot
// drift down by τ per step: each lands within τ of the best one.
// The trust weight: a step that lands at least the best halves it (never below the
// scene's); one accepted within the tolerance keeps it; a rejected one multiplies it by 4.
// With τ = 0 this is the strict rule of the last session exactly.
#pragma once

#include "planner/trajectory.h"

namespace decant::planner {

struct AcceptanceRule {
  double trust_weight = 0;  // the scene's c_trust weight; 0: every step accepted (the paper)
  double tolerance = 0;     // τ, fraction of the particles in [0, 1)
};

// The loop's state between refinement iterations.
struct AcceptedIterate {
  Trajectory q;             // where the next step starts
  int k = 2;                // its iteration
  double in_target = 0;     // its outcome
  double best = 0;          // the most liquid in the target of any accepted iterate
  double trust = 0;         // the trust weight of the next step
};

// The state after Q_C2 (iteration 2) landed `in_target`.
AcceptedIterate accept_initialization(const AcceptanceRule& rule, const Trajectory& q_c2, double in_target);

// The least fraction in the target a step must land to be accepted now.
double acceptance_bar(const AcceptanceRule& rule, const AcceptedIterate& acc);

// Decides the step of iteration k (trajectory q, simulated outcome in_target) that started
// from `acc`, and updates `acc` as @file says. Returns whether it is accepted.
bool accept_step(const AcceptanceRule& rule, AcceptedIterate& acc, int k, const Trajectory& q, double in_target);

// Why the loop ended (plan.json's "stop_reason").
//  kDeltaQ: the paper's criterion, ‖Q_C(k−1) − Q_Ck‖ < stop_delta (Algorithm 1);
//  kOutcome: an accepted refinement step changed the fraction in the target by less than
//    stop_outcome from the iterate it started from — the step made no progress the
//    simulation can tell from noise (an ftol-style test on the quantity the loop
//    maximises; not in the paper, see StopRule);
//  kMaxIterations: the iteration cap; kInfeasible: a solve ended infeasible.
enum class StopReason { kNone, kDeltaQ, kOutcome, kMaxIterations, kInfeasible };
const char* stop_reason_name(StopReason r);  // "", "delta_q", "outcome", "max_iterations", "infeasible"

// The two convergence tests, applied after each refinement step (k >= 3).
// Why the outcome test (measured, README "The planning loop"): with a trust region the
// step ‖ΔQ‖ shrinks only geometrically, by 0.5-0.7× per refinement on the paper's four
// benchmarks (k = 3 → 4: 0.0049 → 0.0025, 0.0034 → 0.0025, 0.0052 → 0.0035,
// 0.0069 → 0.0036 rad), so ‖ΔQ‖ < 1e-3 rad takes 3-4 more passes of ≈ 1 min after the
// outcome has stopped moving (k = 4 there landed −0.09% and +0.04% against its start).
// ‖ΔQ‖ cannot simply be given a larger ε: a 0.0025 rad step of the bottle μ0.5 moved the
// outcome by −1.3%, so ΔQ alone does not say that nothing changes.
struct StopRule {
  double stop_delta = 1e-3;  // rad, RMS over rows (the paper's ε)
  double stop_outcome = 0;   // fraction of the particles; 0: off
};
// After step k (its ‖ΔQ‖ delta_q, accepted or not, landing in_target from an iterate that
// had start_in_target): kDeltaQ, kOutcome or kNone (go on).
StopReason refinement_stop(const StopRule& rule, double delta_q, bool accepted, double start_in_target,
                           double in_target);

}  // namespace decant::planner
