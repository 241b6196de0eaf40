// @file scene_to_problem.h
// @brief A scene (io/scene.h) as the planner's PouringProblem (planner/problem.h).
//
//   robot      <- scene.robot.model (base pose and end effector already set)
//   spheres    <- scene.robot.spheres if given, else the URDF's spheres / fitted ones
//                 (planner::robot_spheres), plus the source container's fitted spheres on
//                 the end effector; self pairs by planner::build_self_collision_pairs
//   field      <- VdbDistanceField of scene.static_obstacles_world() (boxes, meshes, the
//                 target, the other containers)
//   grasp, c_Od and its frame <- robot.grasp, source opening (container frame)
//   c_Os0      <- target pose · target opening centre
//   T, Δt, T_P1, w (both passes), ε <- scene.time, scene.planner
//   hint_height <- planner::hint_height_for_clearance: c_hint's target above c_Os0 at
//                 which the horizontal source container keeps ε (planner/hint_target.h)
//   q_1        <- robot.start; limits from the URDF
// loop_options_from_scene: the planning loop's options from /planner, /time and /gravity.
// Throws decant::Error naming the scene file and what is missing (no robot, no source or
// target, a container not analysed) or inconsistent (planner::PouringProblem::validate).
#pragma once

#include <filesystem>

#include "io/scene.h"
#include "planner/planning_loop.h"
#include "planner/problem.h"

namespace decant::io {

struct ProblemOptions {
  double field_voxel_size = 0.005;  // m, of the obstacles' distance grid
  double field_band = 0.15;         // m, distances resolved up to this
  int container_spheres = 8;        // at most, fitted to the source container
  bool hint_above_target = true;    // false: c_hint targets c_Os0 itself (the paper's)
};

planner::PouringProblem scene_to_problem(const Scene& scene, const ProblemOptions& options = {});

// load_scene + scene_to_problem.
planner::PouringProblem load_pouring_problem(const std::filesystem::path& scene_file,
                                             const ProblemOptions& options = {});

// The planning loop's options as a scene sets them (/planner: max_iterations,
// stop_epsilon, stop_outcome, trust_weight, guide_weight, accept_tolerance, window, fit_epsilon; /time/dt;
// /gravity): what `decant
// plan`, `decant bench paper`, the C API and the scene tests run (cancel, progress and
// on_frame are left unset). Throws decant::Error naming the scene file on a bad window or ε.
planner::LoopOptions loop_options_from_scene(const Scene& scene);

}  // namespace decant::io
