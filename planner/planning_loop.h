// @file planning_loop.h
// @brief Algorithm 1 of the paper end to end: the two-pass initialization, then
//        simulate → analyse streamlines → re-optimize with c_guide* until the trajectory
//        stops changing (§4.2).
//
// One simulation pass moves the source container's level set along T_Od(q_i) (poses per
// row; the engine interpolates within a step) with the target and obstacles static, the
// liquid seeded in the source cavity at q_1. The streamline analyser is a frame sink of
// the simulator: it runs on its own node beside the next steps (engine/simulator.h), and
// every particle whose free flight has ended gets its c_guide* term at once, while the
// rest of the liquid still flows. Nothing waits for the pass to end but the optimizer.
//
// Iteration numbering follows the paper: iterations 1 and 2 are the initialization passes
// (Q_C1, Q_C2; iteration 2 carries the outcome of simulating Q_C2), iteration k ≥ 3
// optimizes (1) with (3) from Q_C(k−1), using the streamlines of simulating Q_C(k−1), and
// then simulates its result Q_Ck for its outcome (and the next iteration's streamlines).
// The loop stops when ‖Q_C(k−1) − Q_Ck‖ < stop_delta (the paper's test), when an accepted
// step changed the fraction in the target by less than stop_outcome from the iterate it
// started from (not in the paper; planner/acceptance.h, StopRule, says why), or after
// max_iterations; PlanResult::stop_reason says which.
//
// Accepting a step (not in the paper; on when trust_weight > 0; planner/acceptance.h).
// c_guide* models the liquid well only near the simulated trajectory, so a refinement step
// can land less liquid than the trajectory it started from (measured: bundled cup 97.4% →
// 96.8% → 92.7%). As in a trust-region method, a step is accepted only if its simulation
// lands at least the best accepted outcome less a tolerance (accept_tolerance, a fraction
// of the particles); then the next iteration starts from it (with its streamlines). A step
// that lands less is rejected: the next iteration starts again from the accepted iterate
// with the same streamlines and 4× the trust weight, i.e. a shorter step in the same
// model; repeated rejections shrink ΔQ until the loop stops on stop_delta. ΔQ is measured
// from the iterate the step started at. With trust_weight = 0 every step is accepted (the
// paper's Algorithm 1).
//
// ‖ΔQ‖ is the root mean square over rows of the per-row joint distance (rad or m):
// sqrt(Σ_i ‖q_i − q'_i‖² / N), so the threshold does not depend on N.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "engine/faults.h"
#include "engine/fluid_model.h"
#include "engine/simulator.h"
#include "kernels/level_set.h"
#include "kernels/vec3.h"
#include "planner/acceptance.h"
#include "planner/initialization.h"
#include "planner/optimizer.h"
#include "planner/problem.h"
#include "planner/streamline_analysis.h"
#include "planner/trajectory.h"

namespace decant::planner {

// The liquid side of a planning problem (io builds it from a scene).
struct LiquidSetup {
  // The liquid world: material, voxel size, step_dt = problem dt, every solid. The poses of
  // solids[source_solid] are replaced by T_Od(q_i) in every pass; the others stay.
  std::shared_ptr<const engine::FluidModel> model;
  std::size_t source_solid = 0;
  // Liquid particles in the source container's frame (seeded in its cavity); placed at
  // T_Od(q_1) when a pass starts.
  std::vector<kernels::Vec3f> particles;
  // Cavities (negative inside) for the outcome: the source's in its own frame, the
  // target's in its frame at target_pose.
  std::shared_ptr<const kernels::LevelSet> source_cavity;
  std::shared_ptr<const kernels::LevelSet> target_cavity;
  kernels::Pose target_pose;
};

// Where the liquid ended after a pass, as fractions of the particle count.
struct Outcome {
  double in_target = 0, in_source = 0, spilled = 0;
  std::size_t particles = 0;
};

struct PassProgress {
  std::string label;  // e.g. "iteration 3: simulate"
  long done = 0, total = 0;
};

struct LoopOptions {
  int max_iterations = 8;          // refinement iterations (k ≥ 3) at most
  double stop_delta = 0.01;        // ‖ΔQ‖ (rad, RMS over rows) that ends the loop
  double guide_weight = 1000.0;    // w of c_guide* = w · mean miss (energies/guidance.h, Scale::Mean)
  // Weight of c_trust around the accepted iterate (energies/trust_region.h); 0: the paper's
  // loop (every iterate accepted, no trust region). > 0: the trust region adapts (@file).
  double trust_weight = 0.0;
  // τ of the acceptance rule (planner/acceptance.h): a step is accepted if it lands at least
  // the best accepted fraction in the target less τ. 0: the strict rule.
  double accept_tolerance = 0.0;
  // Stop when an accepted refinement step moves the fraction in the target by less than
  // this (a fraction of the particles) from its start iterate (planner/acceptance.h). 0: off.
  double stop_outcome = 0.0;
  StreamlineParams streamline;     // K, ε; dt and gravity are taken from the setup
  const std::atomic<bool>* cancel = nullptr;              // polled every simulation step and
                                                          // every objective evaluation
  std::function<bool()> cancel_requested;                 // optional, polled with `cancel`
  std::function<void(const PassProgress&)> progress;      // called from the caller's thread
  // Sees every frame of every pass (iteration k), on the analyser's node, after the
  // analysis of that frame: serial, beside the next simulation steps. Optional.
  std::function<void(int k, const engine::Frame&)> on_frame;
};

struct PassResult {
  Outcome outcome;
  std::size_t valid_streamlines = 0;    // particles with an S2 (paper Fig. 12 right)
  std::size_t early_terms = 0;          // c_guide* terms built before the pass ended
  double simulate_seconds = 0;          // the pass, wall clock (analysis overlapped)
  double analyse_seconds = 0;           // time inside the analyser node
  double cpu_seconds = 0;               // process CPU time during the pass
  std::size_t analyser_bytes = 0;       // memory the analysis held
  int steps = 0;
  int max_pressure_iterations = 0;
  engine::FaultTotals faults;           // numerical faults of the pass's steps (engine/faults.h)
};

struct LoopIteration {
  int k = 0;
  std::vector<TermValue> energies;      // at Q_Ck, per term
  double delta_q = 0;                   // ‖Q_C(k−1) − Q_Ck‖ (iteration 1: from q_i = q_1)
  bool simulated = false;               // iteration 1 is not simulated
  PassResult pass;                      // the simulation of Q_Ck
  double optimize_seconds = 0;
  double wall_seconds = 0;
  double busy_cores = 0;                // process CPU seconds / wall seconds
  int start_k = 0;                      // k ≥ 3: the accepted iterate the step started from
  double trust_weight = 0;              // k ≥ 3: the weight of c_trust used
  double accept_bar = 0;                // k ≥ 3: the least fraction in the target it needed
  bool accepted = true;                 // k ≥ 3: the step was accepted (see @file)
  double outcome_change = 0;            // k ≥ 3: in_target − its start iterate's in_target
  SolveRecord solve;                    // the optimization that produced Q_Ck
  Trajectory trajectory;                // Q_Ck
};

struct PlanResult {
  std::vector<LoopIteration> iterations;
  Trajectory final_trajectory;          // the simulated iteration with the most liquid in the target
  Outcome final_outcome;
  int final_k = 0;                      // which iteration that is
  bool converged = false;               // stop_reason is kDeltaQ or kOutcome
  StopReason stop_reason = StopReason::kNone;
  bool feasible = false;
  std::string infeasible;               // why not, when not feasible
  double seconds = 0;
};

// Simulates `q` and analyses every particle's streamline; c_guide* terms go into `guide`
// (if not null) as particles settle. Throws decant::Cancelled when options.cancel is set.
PassResult simulate_pass(const PouringProblem& problem, const LiquidSetup& liquid,
                         const Trajectory& q, const LoopOptions& options,
                         class GuidanceEnergy* guide, const std::string& label, int k = 0);

// Classifies particles (world) at the end of a pass, the source at `source_pose`.
Outcome classify_outcome(const LiquidSetup& liquid, const std::vector<kernels::Vec3f>& positions,
                         const kernels::Pose& source_pose);

// T_Od(q) for every row of q (world <- source container).
std::vector<kernels::Pose> container_poses(const PouringProblem& problem, const Trajectory& q);

// Algorithm 1. `on_iteration` (optional) sees every iteration as soon as it is complete
// (the CLI writes its record to disk there). Throws decant::Cancelled if cancelled.
// `resume` (optional): iterations completed by an earlier run (at least 1 and 2, each with
// its trajectory and outcome): the loop replays their acceptance decisions from the
// outcomes, re-simulates the accepted iterate to rebuild its streamlines and continues;
// the simulation is deterministic, so the result is the one an uninterrupted run gives.
PlanResult plan(const PouringProblem& problem, const LiquidSetup& liquid, const LoopOptions& options,
                const std::function<void(const LoopIteration&)>& on_iteration = {},
                const std::vector<LoopIteration>* resume = nullptr);

// The final trajectory's iteration: the simulated iteration with a feasible solve that
// landed the most liquid in the target, the earliest of equals (an accepted step within
// the tolerance of the best is never chosen over it); nullptr if there is none.
const LoopIteration* best_simulated_iteration(const std::vector<LoopIteration>& iterations);

// ‖a − b‖ as defined above.
double trajectory_distance(const Trajectory& a, const Trajectory& b);

}  // namespace decant::planner
