// @file cmd_simulate.h
// @brief `decant simulate SCENE [--trajectory CSV] --out DIR [--every K]`: one simulation
//        pass of the scene's liquid along a given trajectory (or the start pose held still),
//        writing OpenVDB frames and a summary.
//
// The pass is the planning loop's own (planner::simulate_pass on io::scene_to_liquid), so a
// trajectory `decant plan` wrote gives here the very frames its pass gave there (the
// simulation is deterministic and bitwise independent of the thread count).
//
// DIR receives, each file written atomically (temporary name, then rename):
//   frame_NNNNNN.vdb   every K-th step, step 0 (the liquid at rest at q_1) included, and the
//                      last step: points "liquid" with "v" and "id", the "particle_count"
//                      grid; with --surface also the liquid "surface" level set and every
//                      solid's level set at its pose (the source follows the trajectory)
//                      (io/vdb_frames.h)
//   simulate.json      the summary (also on stdout), schema "decant.simulate/1":
//     {"schema", "scene", "trajectory": CSV path | "still", "steps", "dt", "duration",
//      "particles", "threads", "frames": {"count", "every", "surface", "dir"},
//      "outcome": {"in_target", "in_source", "spilled", "particles"},
//      "seconds": {"simulate", "analyse", "cpu"},
//      "stats": {"max_substeps", "max_pressure_iterations", "max_pressure_residual",
//                "max_active_voxels", "max_speed", "stuck_particles",
//                "median_step_seconds", "valid_streamlines"}}
//
// The trajectory CSV (io/trajectory_io.h: "time,<joint>,…") must name the scene robot's
// movable joints in chain order, have the scene's dt, and hold at least steps + 1 rows
// (without --steps/--duration: exactly the scene's N = T/dt + 1). SIGINT/SIGTERM stop the
// pass within one step (exit 130; the frames written so far stay).
#pragma once

#include <string>

namespace decant::cli {

struct SimulateOptions {
  std::string scene;
  std::string trajectory;   // CSV; empty: q_1 held still
  std::string out;
  int every = 10;           // write every K-th step
  int steps = -1;           // < 0: the whole trajectory (or the scene's T)
  double duration = -1;     // s; < 0: not given (steps = round(duration / dt))
  bool surface = false;     // also the liquid surface and the solids' level sets
  std::string memory_budget;  // "8G", "40%"...; empty: half of the machine's memory (io/memory_budget.h)
  bool quiet = false;
};

// Returns the process exit code: 0 done, 1 failed, 130 interrupted.
int run_simulate(const SimulateOptions& options);

}  // namespace decant::cli
