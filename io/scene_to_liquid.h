// @file scene_to_liquid.h
// @brief A scene's liquid world (io/scene.h) as the planning loop's LiquidSetup
//        (planner/planning_loop.h): the fluid model, its solids, the seeded liquid.
//
//   voxel h      <- 2 × liquid.particle_spacing (8 particles per voxel, 2×2×2); with a
//                   particle count instead, the spacing is (fill volume / count)^(1/3)
//   solids       <- (containers: walls grown outward by LiquidOptions::wall_growth voxels)
//                   [0] the source container (its poses follow T_Od(q_i) in a pass),
//                   [1] the target at its pose, then the obstacle boxes, meshes and other
//                   containers, each a level set in its own frame
//   particles    <- seeded in the source cavity (container frame) up to the fill height,
//                   fraction or count (kernels/seed.h: 8 per voxel, fixed seed)
//   domain       <- a walled box around everything the liquid can reach: the obstacles'
//                   bounds and the robot's reach around its base, 0.3 m below the lowest
//                   obstacle (a floor that catches spills, so nothing falls for ever)
//   material     <- liquid.viscosity, density, flip_ratio; scene.gravity; time.dt
#pragma once

#include "io/scene.h"
#include "planner/planning_loop.h"

namespace decant::io {

struct LiquidOptions {
  double voxel_size = 0.0;  // m; 0: from the scene (2 × particle spacing)
  // Containers' walls are grown outward by this many voxels for the simulation
  // (planner::simulation_solid): a wall thinner than a voxel leaks.
  double wall_growth = 1.5;
};

// Throws decant::Error naming the scene file if it has no robot, no source with a fill,
// no target, or containers that were not analysed.
planner::LiquidSetup scene_to_liquid(const Scene& scene, const LiquidOptions& options = {});

}  // namespace decant::io
