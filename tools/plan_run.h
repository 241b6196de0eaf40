// @file plan_run.h
// @brief `decant plan SCENE --out DIR` (Algorithm 1 end to end) and `--resume DIR`.
//
// DIR receives, each written atomically as soon as it is known:
//   plan.json              the record (io/plan_record_io.h), rewritten after every iteration
//   trajectory_kNN.csv     Q_Ck of every iteration (what --resume continues from)
//   trajectory.csv/.json   the final trajectory
//   filmstrip_kNN.png      six moments of each simulated pass (liquid coloured by speed)
//   outcome.png            liquid in target / source / spilled per iteration
//   energies.png           every energy term per iteration (log scale)
//   frames/kNN/frame_*.vdb the liquid of each pass every outputs.frame_every steps, with the
//                          containers and obstacles as level sets (if outputs.frames)
// SIGINT/SIGTERM stop the run within one simulation step; completed iterations stay on
// disk and `decant plan --resume DIR` continues after the last one with the same result
// an uninterrupted run gives (the simulation is deterministic).
#pragma once

#include <string>

#include "io/scene.h"
#include "io/scene_to_problem.h"
#include "planner/planning_loop.h"

namespace decant::cli {

struct FullPlanOptions {
  std::string scene;            // scene file (with --resume: optional, default DIR/scene path)
  std::string out;              // output directory
  bool resume = false;
  int max_iterations = -1;      // refinement iterations; < 0: the scene's
  bool frames = true;           // write VDB frames (also needs outputs.frames in the scene)
  bool quiet = false;
  std::string memory_budget;    // --memory-budget: "8G", "40%", …; empty: half the memory (io/memory_budget.h)
};

// The planning loop's options as a scene sets them (io/scene_to_problem.h, shared with the
// scene tests and the C API).
using io::loop_options_from_scene;

// Returns the process exit code: 0 feasible, 1 infeasible or failed, 130 interrupted.
int run_full_plan(const FullPlanOptions& options);

}  // namespace decant::cli
