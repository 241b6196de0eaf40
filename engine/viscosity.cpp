// The viscosity slot (engine/viscosity.h): one implicit variational viscous step
// (kernels/viscosity_solve.h, Batty & Bridson 2008) on the substep's grids.
#include "engine/viscosity.h"

#include <spdlog/spdlog.h>

#include "kernels/viscosity_solve.h"

namespace decant::engine {

kernels::ViscosityResult apply_viscosity(const FluidModel& model, FluidState& state, double dt) {
  kernels::ViscosityResult r;
  if (model.viscosity == 0) {  // mu = 0: the kernel is skipped entirely
    r.skipped = true;
    return r;
  }
  kernels::ViscosityParams p;
  p.h = model.voxel_size;
  p.dt = dt;
  p.density = model.density;
  p.viscosity = model.viscosity;
  p.weight = &state.weight;  // face masses in FLIP's measure: momentum is conserved as G2P sees it
  kernels::ViscosityOptions opt;
  opt.tolerance = model.viscosity_tolerance;
  opt.warm_start = true;  // state.viscosity_ws solves this liquid every step (or substep)
  // The solve's buffers (~120 bytes per cell near the liquid) live in the state: allocated
  // afresh each substep, their first-touch page faults cost more than the solve (dam break
  // at 0.04 m, 2 threads: ~115 ms against ~18 ms per substep).
  r = kernels::solve_viscosity(state.topology, p, state.phi, state.fraction, state.u_solid, state.u, opt,
                               state.viscosity_ws, model.threaded);
  if (r.iterations > 0 && !(r.residual <= opt.tolerance))
    spdlog::debug("viscosity: residual {:.3g} after {} iterations ({} unknowns)", r.residual, r.iterations, r.unknowns);
  return r;
}

}  // namespace decant::engine
