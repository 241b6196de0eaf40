// @file viscosity.h
// @brief The viscosity slot of the step: the graph node kViscosity (between gravity and
// pressure) calls apply_viscosity: the implicit solve u** - u* = dt mu div(grad u** +
// grad u**^T) (Algorithm 2) in the variational form of Batty & Bridson 2008, "Accurate
// viscous free surfaces" (kernels/viscosity_solve.h).
//
// What the slot sees (all in `state`, valid when it runs; layout in kernels/sparse_grid.h):
//  - state.u[a][block*512+local]: MAC velocity component a (0 x, 1 y, 2 z) on the lower
//    a-face of each cell, m/s, after P2G and gravity (u*). Write u** back in place.
//  - state.weight[a]: P2G weight sums per face (> 0: the face has particle data).
//  - state.phi: liquid level set at cell centres (negative in liquid), metres; liquid
//    volume fractions of cells, faces and edges (Batty & Bridson) derive from it, e.g.
//    by fraction_inside on the interpolated corner values (kernels/solids.h).
//  - state.fraction[a], state.u_solid[a]: open (non-solid) face fractions and the solid
//    velocity on each face: the no-slip boundary condition of the viscous solve.
//  - state.topology: blocks, 27-neighbour table, active voxels; neighbours across block
//    boundaries via topology.neighbour / cell_index.
//  - model.viscosity (Pa s, constant) and model.density: the kinematic viscosity is
//    mu / rho. A per-particle viscosity would be a new particle array in FluidState,
//    transferred to cell centres in this node with the P2G weights.
//  - dt: the substep length, seconds. model.threaded: whether kernels may use threads.
// Determinism: keep to gather-style kernels and fixed-order reductions (kernels/pressure.h
// shows the pattern: PCG with chunked dot products, red-black smoothing).
#pragma once

#include "engine/fluid_model.h"
#include "engine/fluid_state.h"

namespace decant::engine {

// One implicit viscous step on state.u (kernels::solve_viscosity with state.viscosity_ws as
// its buffers). model.viscosity == 0 returns at once (result.skipped) without touching u.
kernels::ViscosityResult apply_viscosity(const FluidModel& model, FluidState& state, double dt);

}  // namespace decant::engine
