// @file scenes.h
// @brief Reference scenes built in code: the dam break that compares engines here
// (`decant bench dambreak`, bench/engine_bench.cpp) and a tank at rest.
#pragma once

#include <memory>

#include "engine/fluid_model.h"
#include "engine/fluid_state.h"

namespace decant::engine {

struct SceneSetup {
  std::shared_ptr<FluidModel> model;
  FluidState state;
};

// Box 3.0 (x) x 1.5 (y) x 2.0 (z) m with walls; two liquid blocks [0,0.5]x[0,1.125]x[0,0.75]
// and [2.5,3.0]x[0.375,1.5]x[0,0.75]; step 1/60 s; 8 particles per voxel (about 105k
// at voxel 0.04 m, 840k at 0.02 m).
SceneSetup dam_break(double voxel = 0.04);

// Liquid of depth `depth` at rest filling the floor of the box [0,size]^2 x [0,height].
SceneSetup tank(double voxel, const Eigen::Vector3d& size, double depth);

}  // namespace decant::engine
