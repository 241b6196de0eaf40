// The viscosity slot (engine/viscosity.h): one implicit variational viscous step
// (kernels/viscosity_solve.h, Batty & Bridson 2008) on the substep's grids.
#include "engine/viscosity.h"

#include <spdlog/spdlog.h>

#include <algorithm>

#include "kernels/viscosity_solve.h"

namespace decant::engine {
namespace {

// The solve's buffers (~120 bytes per cell near the liquid) are reused between substeps:
// allocated afresh each substep, their first-touch page faults cost more than the solve
// (dam break at 0.04 m, 2 threads: ~115 ms against ~18 ms per substep). They belong in
// FluidState (a field `kernels::ViscositySystem viscosity_ws;`, written by kViscosity),
// which is used as soon as it exists. Until then each thread that runs the node keeps one
// set (scratch only: every value is rebuilt by each solve, so results do not depend on
// it), dropped when a much smaller topology comes (memory follows the current scene).
template <class State>
kernels::ViscosityResult solve(const kernels::ViscosityParams& p, State& state, bool threaded) {
  const kernels::ViscosityOptions opt;
  if constexpr (requires { state.viscosity_ws; }) {
    return kernels::solve_viscosity(state.topology, p, state.phi, state.fraction, state.u_solid, state.u, opt,
                                    state.viscosity_ws, threaded);
  } else {
    thread_local kernels::ViscositySystem ws;
    thread_local std::size_t cells = 0;
    const std::size_t now = state.topology.num_cells();
    if (4 * now < cells) ws = kernels::ViscositySystem{};
    cells = std::max(cells / 2, now);
    return kernels::solve_viscosity(state.topology, p, state.phi, state.fraction, state.u_solid, state.u, opt, ws,
                                    threaded);
  }
}

}  // namespace

int apply_viscosity(const FluidModel& model, FluidState& state, double dt) {
  if (model.viscosity == 0) return 0;  // mu = 0: the kernel is skipped entirely
  kernels::ViscosityParams p;
  p.h = model.voxel_size;
  p.dt = dt;
  p.density = model.density;
  p.viscosity = model.viscosity;
  p.weight = &state.weight;  // face masses in FLIP's measure: momentum is conserved as G2P sees it
  const kernels::ViscosityResult r = solve(p, state, model.threaded);
  if (r.iterations > 0 && !(r.residual <= kernels::ViscosityOptions{}.tolerance))
    spdlog::debug("viscosity: residual {:.3g} after {} iterations ({} unknowns)", r.residual, r.iterations, r.unknowns);
  return r.iterations;
}

}  // namespace decant::engine
