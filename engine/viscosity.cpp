// The viscosity slot (engine/viscosity.h): one implicit variational viscous step
// (kernels/viscosity_solve.h, Batty & Bridson 2008) on the substep's grids.
#include "engine/viscosity.h"

#include <spdlog/spdlog.h>

#include "kernels/viscosity_solve.h"

namespace decant::engine {
namespace {

// The solve's buffers are reused between substeps when FluidState holds them (a field
// `kernels::ViscositySystem viscosity_ws;`, written by kViscosity): on the dam break at
// 0.04 m that is the difference between ~18 ms and ~90 ms per solve (first-touch page
// faults of ~12 MB). Until the field exists they are allocated per call.
template <class State>
kernels::ViscosityResult solve(const kernels::ViscosityParams& p, State& state, bool threaded) {
  const kernels::ViscosityOptions opt;
  if constexpr (requires { state.viscosity_ws; }) {
    return kernels::solve_viscosity(state.topology, p, state.phi, state.fraction, state.u_solid, state.u, opt,
                                    state.viscosity_ws, threaded);
  } else {
    kernels::ViscositySystem ws;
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
