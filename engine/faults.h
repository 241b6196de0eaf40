// @file faults.h
// @brief Numerical faults of a substep (issue 10): counted in StepStats, and the ones that
// invalidate the result turned into an error naming the step, the substep and the kernel.
//
//   fault                                  counted in StepStats       stops the pass
//   NaN/Inf written by a kernel            non_finite                 always (simulator.cpp)
//   pressure solve above its tolerance     pressure_unconverged       residual > kPressureFailResidual
//                                                                     or not finite
//   a particle moving > cfl voxels         cfl_overruns, max_cfl      no (the next substep is shorter)
//   more substeps than max_substeps        —                          always (simulator.cpp)
//   a particle outside the domain box      escaped_particles          no (it counts as spilled)
//
// Why these thresholds: the CFL split uses the speed at the start of a substep, so the
// RK2 path may overshoot it a little (gravity's gain is already included); a pressure
// solve that stops at 1e-4 instead of 1e-5 leaves a divergence the next substep removes,
// but one above 1e-2 left 1% of the velocity's divergence: the liquid gains or loses
// volume visibly and the pass is no longer the paper's incompressible flow.
#pragma once

#include <Eigen/Geometry>

#include <optional>
#include <vector>

#include "engine/fluid_state.h"
#include "kernels/pressure.h"

namespace decant::engine {

// The faults of a run of steps (a pass, a benchmark): what plan.json, simulate.json and
// `decant bench --json` report (README, "Reliability"). Sums over steps, except max_cfl
// (the largest of any substep) and escaped_particles (the most outside at the end of any
// one step: StepStats counts the particles outside, not the departures).
struct FaultTotals {
  int steps = 0;                       // steps added
  std::size_t non_finite = 0;          // NaN/Inf values (non-zero only in a failed step)
  long pressure_unconverged = 0;       // substeps whose pressure solve ended above tolerance
  int pressure_unconverged_steps = 0;  // steps with at least one such substep
  std::size_t cfl_overruns = 0;        // particle-substeps beyond cfl voxels
  double max_cfl = 0;                  // voxels
  std::size_t escaped_particles = 0;   // max over steps
  int first_escape_step = -1;          // the first step with a particle outside (-1: none)
  void add(const StepStats& s) {
    ++steps;
    non_finite += s.non_finite;
    pressure_unconverged += s.pressure_unconverged;
    pressure_unconverged_steps += s.pressure_unconverged > 0 ? 1 : 0;
    cfl_overruns += s.cfl_overruns;
    max_cfl = max_cfl > s.max_cfl ? max_cfl : s.max_cfl;
    if (s.escaped_particles > 0 && first_escape_step < 0) first_escape_step = s.step;
    escaped_particles = escaped_particles > s.escaped_particles ? escaped_particles : s.escaped_particles;
  }
};

// Relative residual above which a pressure solve invalidates the pass.
inline constexpr double kPressureFailResidual = 1e-2;

// Counts a solve that ended above `tolerance` in stats.pressure_unconverged; throws
// decant::Error naming the step, substep and kernel 'pressure' beyond kPressureFailResidual.
void check_pressure_solve(const kernels::PressureResult& r, double tolerance, int max_iterations, int substep,
                          StepStats& stats);

// Largest particle displacement of the substep in voxels (|x - previous| / h) into
// stats.max_cfl (max over substeps); particles beyond `cfl` voxels into stats.cfl_overruns.
void count_cfl_overruns(const std::vector<kernels::Vec3f>& position, const std::vector<kernels::Vec3f>& previous,
                        double h, double cfl, StepStats& stats, bool threaded);

// Particles farther than `tolerance` outside `domain` (after push-out) into
// stats.escaped_particles (the count after the last substep, not a sum).
void count_escaped(const std::vector<kernels::Vec3f>& position, const std::optional<Eigen::AlignedBox3d>& domain,
                   double tolerance, StepStats& stats, bool threaded);

}  // namespace decant::engine
