// @file plan_record_io.h
// @brief The record of a planning run (planner/planning_loop.h) as DIR/plan.json.
//
// Schema (fractions in [0, 1]; seconds wall clock; iterations 1 and 2 are the
// initialization passes, iteration 2 carrying the outcome of simulating Q_C2):
//   {"schema": "decant.plan/1",
//    "feasible": bool, "infeasible": "...", "converged": bool, "seconds": s,
//    "stop_reason": "delta_q" (the paper's ‖ΔQ‖ < stop_epsilon) | "outcome" (an accepted
//                   step moved the fraction in the target by less than stop_outcome) |
//                   "max_iterations" | "infeasible" | "" (still running),
//    "iterations": [{"k": 1,
//                    "energies": {"smooth": …, "obs_static": …, "orient": …, "guide": …},
//                    "delta_q": rad (RMS over rows),
//                    k ≥ 3 only (planner/acceptance.h; replayed on --resume, not read back):
//                    "start_k": k, "trust_weight": w, "accept_bar": least fraction in the
//                    target it needed (best accepted − tolerance), "accepted": bool,
//                    "outcome_change": in_target − the start iterate's,
//                    "outcome": {"in_target", "in_source", "spilled", "particles"} | null,
//                    "seconds": {"simulate", "analyse", "optimize", "wall"},
//                    "busy_cores": CPU seconds / wall seconds,
//                    "streamlines": {"valid", "early_terms"},
//                    "max_pressure_iterations": n,
//                    "analyser_bytes": n,
//                    "faults": <faults, below> | null (iteration 1: not simulated),
//                    "solve": <solve record of io/solve_record_io.h>}, …],
//    "final": {"outcome": {…}, "iteration": k}}
// faults (engine/faults.h, FaultTotals; the same object in simulate.json and in
// `decant bench dambreak --json`):
//   {"steps": n, "non_finite": n, "pressure_unconverged": substeps,
//    "pressure_unconverged_steps": n, "cfl_overruns": particle-substeps, "max_cfl": voxels,
//    "escaped_particles": max over steps, "first_escape_step": step | -1}
#pragma once

#include <filesystem>

#include <nlohmann/json.hpp>

#include "planner/planning_loop.h"

namespace decant::io {

nlohmann::json outcome_to_json(const planner::Outcome& o);
nlohmann::json faults_to_json(const engine::FaultTotals& f);
// Reads faults_to_json's object back; throws decant::Error naming the field.
engine::FaultTotals faults_from_json(const nlohmann::json& j);
nlohmann::json iteration_to_json(const planner::LoopIteration& it);
// The whole plan.json document from the iterations so far (`result` may be partial: the
// CLI rewrites plan.json after every iteration so a stopped run keeps what it finished).
nlohmann::json plan_to_json(const planner::PlanResult& result);
// Reads back what iteration_to_json wrote, enough to resume: k, delta_q, outcome,
// seconds, faults (absent in records written before faults were recorded: zeros). The trajectory of an iteration is stored beside it (trajectory_kNN.csv).
planner::LoopIteration iteration_from_json(const nlohmann::json& j);

}  // namespace decant::io
