// @file fluid_model.h
// @brief FluidModel: everything about the liquid world that does not change during a pass
// (MuJoCo's mjModel): voxel size, material, gravity, numerical parameters, the domain
// and the solids (each a level set in its own frame plus its poses over time).
//
// SI units, z up. The model is immutable once a Simulator holds it; the mutable part of
// the world is FluidState (engine/fluid_state.h).
//
// @code
//   auto model = std::make_shared<engine::FluidModel>();
//   model->voxel_size = 0.01;
//   model->domain = Eigen::AlignedBox3d(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1));
//   engine::SolidModel cup;                       // a container held by the robot
//   cup.level_set = kernels::level_set_from_grid(mesh_ls.grid);
//   cup.poses = poses_from_kinematics;            // poses[i] at the start of step i
//   model->solids.push_back(cup);
//   engine::FluidState state = engine::seed_state(*model, cavity_region);
//   engine::Simulator sim(model, std::move(state));
//   sim.add_frame_sink([](const engine::Frame& f) { /* runs beside the next step */ });
//   sim.run(1000);
// @endcode
#pragma once

#include <Eigen/Geometry>

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "kernels/level_set.h"
#include "kernels/pressure.h"
#include "kernels/rigid.h"

namespace decant::engine {

// A rigid solid: a level set in its own frame (negative inside the material) and its
// world-from-solid poses. poses[i] is the pose at the start of step i (t = i * step_dt);
// inside a step the pose is interpolated (lerp + slerp) and the solid's linear and
// angular velocity enter the boundary condition. One pose: a static solid. Past the end
// of the list the last pose holds. Simulator::set_solid_pose overrides the next pose.
struct SolidModel {
  std::string name;
  std::shared_ptr<const kernels::LevelSet> level_set;
  std::vector<kernels::Pose> poses{kernels::Pose{}};
};

struct FluidModel {
  // --- discretization --------------------------------------------------------------
  double voxel_size = 0.04;          // h, metres (cell edge of the MAC grid)
  double step_dt = 0.01;             // one user step (a frame), seconds
  double cfl = 2.0;                  // max voxels a particle moves in one substep
  int max_substeps = 64;             // a step needing more is an error (runaway velocity)
  // --- material ----------------------------------------------------------------------
  double density = 1000.0;           // kg/m^3
  double viscosity = 0.001;          // dynamic, Pa s (water); used by the viscosity slot
  // Relative residual |b - A x|/|b| at which the viscosity solve stops (b = M u*: the
  // face momenta). 1e-4: the error it leaves is ~1e-4 of the flow's momentum (A >= M), a
  // few per mille of a step's viscous change, far below FLIP's noise. Measured at the
  // paper's stiffness (2 mu dt / (rho h^2) = 1.1, the cup at mu 0.5 Pa s): a ball's shear
  // loses 0.660171 of its energy in 30 steps at 1e-4, 0.660505 at 1e-5 and 0.660515 at
  // 1e-9 (0.05% and 0.002% of the converged loss; 1e-3: 0.656158, 0.7%; test
  // SceneViscosity.DefaultToleranceDissipatesAsAConvergedSolve). On the paper cup mu 0.5
  // along its Q_C2 (bench/pour_bench, 1500 steps, 2 threads, two alternating pairs) 1e-5
  // -> 1e-4: median iterations 44 -> 29, the viscosity node 14.2 / 13.0 -> 11.5 / 10.0 s,
  // the pass 56.9 / 54.0 -> 53.8 / 50.3 s, in the target 92.16 -> 91.97% (within what
  // the CFL study's runs differ by). It was 1e-5 (from 1e-6) until session 12.
  double viscosity_tolerance = 1e-4;
  // The implicit viscous step runs once per step, over the whole step_dt, in the step's
  // first substep, instead of in every CFL substep: backward Euler is unconditionally
  // stable, so the CFL split (an advection limit) need not split it, and step_dt is the
  // paper's time step (Table 1: 0.01 s), at which every unsplit step solves anyway.
  // Substeps then split advection and pressure only; the viscous change of a step no
  // longer depends on how many substeps the split made (test
  // SceneViscosity.OncePerStepDissipatesTheSameWhateverTheSplit). Cup mu 0.5 along its Q_C2
  // (bench/pour_bench, 1500 steps, 2 threads, 2213 substeps), three adjacent pairs: the
  // viscosity node 21.4 -> 15.6, 16.5 -> 14.5 and 20.6 -> 14.1 s; the pass 69.6 -> 62.5,
  // 53.4 -> 57.2 and 65.6 -> 56.9 s (the VM's noise covers the gain in one pair); spilled
  // 8.13 -> 7.78% (the CFL 1 / 1.5 / 2 runs, all per substep, spilled 7.86 / 8.82 /
  // 8.13%). false: a solve in every substep at the substep's dt (pour bench's
  // --viscosity-every-substep; bitwise the engine before).
  bool viscosity_once_per_step = true;
  Eigen::Vector3d gravity{0.0, 0.0, -9.81};  // m/s^2
  // --- transfer ----------------------------------------------------------------------
  double flip_ratio = 0.97;          // FLIP/PIC blend: 1 = pure FLIP, 0 = pure PIC
  double particle_radius = 0.875;    // liquid level set radius, in voxels (Batty: 1.01 sqrt(3)/2)
  int extrapolation_layers = 3;      // face layers the velocity is extended beyond the liquid
  double push_out_margin = 0.1;      // particles are kept this many voxels outside solids
  // --- pressure ----------------------------------------------------------------------
  double pressure_tolerance = 1e-5;  // relative residual |r|/|b| of the pressure solve
  int pressure_max_iterations = 1000;
  kernels::Preconditioner preconditioner = kernels::Preconditioner::kMultigrid;
  // --- world -------------------------------------------------------------------------
  std::optional<Eigen::AlignedBox3d> domain;  // walls of a box; nullopt: open space
  std::vector<SolidModel> solids;
  // --- execution ---------------------------------------------------------------------
  int max_frame_lag = 4;             // frames a sink may fall behind before steps wait
  bool threaded = true;              // false: every kernel runs serially (tests)

  // Throws decant::Error naming the first parameter out of range.
  void validate() const;
};

}  // namespace decant::engine
