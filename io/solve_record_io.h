// @file solve_record_io.h
// @brief The optimizer's records (planner/optimizer.h, planner/initialization.h) as JSON.
//
// solve.json of `decant plan --init-only`:
//   {"feasible": bool, "infeasible": "...", "seconds": s,
//    "passes": [ <solve record>, ... ], "phase_end": [{"pass": "pass1", "opening_distance_m": …,
//    "hint_distance_m": …, "horizontal_offset_m": …, "height_m": …, "axis_tilt_deg": …}, …]}
//    (planner::PhaseEndReport)
// A solve record: {"pass", "parameterization", "status", "feasible", "infeasible",
//   "variables", "evaluations", "gradient_evaluations", "seconds", "seconds_per_evaluation",
//   "objective", "terms": {name: value}, "families": [{"name", "unit", "enforced_as",
//   "worst", "step", "where"}], "iterations": [{"outer", "evaluations", "seconds",
//   "objective", "terms", "families", "constraints": {name: {"values": [...],
//   "multipliers": [...]}}, "rho", "nlopt_feasible"}]}
// Non-finite numbers (e.g. "no constraint" = −inf) are written as null.
#pragma once

#include <nlohmann/json.hpp>

#include "planner/initialization.h"
#include "planner/optimizer.h"

namespace decant::io {

nlohmann::json solve_record_to_json(const planner::SolveRecord& record);
nlohmann::json initialization_to_json(const planner::InitializationResult& result);

}  // namespace decant::io
