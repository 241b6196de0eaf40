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
