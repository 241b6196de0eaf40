// @file fluid_state.h
// @brief FluidState: what changes during a pass (MuJoCo's mjData). Each field says which
// graph node (engine/simulator.h) writes it, so the step's data flow reads off this file.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "engine/fluid_model.h"
#include "kernels/pressure.h"
#include "kernels/solids.h"
#include "kernels/sparse_grid.h"
#include "kernels/transfer.h"
#include "kernels/vec3.h"
#include "kernels/viscosity_solve.h"

namespace decant::engine {

// The nodes of one substep, in graph order (kFrame runs once per step).
enum class Node : int {
  kTopology, kSolidFractions, kParticlesToGrid, kLiquidLevelSet, kGravity, kViscosity,
  kPressure, kExtrapolate, kGridToParticlesAdvect, kPushOut, kFrame, kCount
};
inline constexpr int kNodeCount = static_cast<int>(Node::kCount);
const char* node_name(Node n);

struct StepStats {
  int step = -1;                    // index of the step these figures belong to
  int substeps = 0;
  double min_substep_dt = 0;        // seconds
  std::size_t active_voxels = 0;    // max over substeps
  std::size_t blocks = 0;           // allocated 8^3 blocks (num_cells / 512), max over substeps
  std::size_t liquid_cells = 0;     // pressure unknowns, max over substeps
  int pressure_iterations = 0;      // max over substeps
  double pressure_residual = 0;     // max final relative residual over substeps
  int multigrid_levels = 0;
  int viscosity_iterations = 0;     // kViscosity: PCG iterations, max over substeps (0: mu = 0)
  double viscosity_residual = 0;    // kViscosity: max final relative residual over substeps
  int viscosity_solves = 0;         // kViscosity: solves in the step (1 with viscosity_once_per_step; 0: mu = 0)
  std::size_t stuck_particles = 0;  // push-out found no solid normal (deep inside a solid)
  double max_speed = 0;             // m/s, particles, at the start of the last substep
  double cfl_speed = 0;             // m/s, the particles' speed the CFL split bounded in the
                                    // last substep: max_speed, or the fastest once the fastest
                                    // 0.1% are set aside where max_speed would split (simulator.cpp)
  double max_solid_speed = 0;       // m/s, bound of any solid's surface speed in this step
                                    // (kernels::max_surface_speed); enters the CFL limit
  std::array<double, kNodeCount> node_seconds{};  // wall time per node, summed over substeps
  double seconds = 0;               // wall time of the whole step
  // --- numerical faults (issue 10; engine/faults.h says which stop the pass) ------------
  std::size_t non_finite = 0;          // NaN/Inf values a kernel wrote (the step then fails)
  int pressure_unconverged = 0;        // kPressure: substeps whose solve ended above tolerance
  std::size_t cfl_overruns = 0;        // kGridToParticlesAdvect: particles that moved > cfl voxels in a substep
  double max_cfl = 0;                  // kGridToParticlesAdvect: largest displacement in voxels, max over substeps
  std::size_t escaped_particles = 0;   // kPushOut: particles outside the domain after the step
};

struct FluidState {
  // --- particles (structure of arrays; index j is the same parcel for the whole pass) --
  std::vector<kernels::Vec3f> position;  // set by seeding; written by kGridToParticlesAdvect, kPushOut
  std::vector<kernels::Vec3f> velocity;  // set by seeding; written by kGridToParticlesAdvect, kPushOut
  std::vector<uint32_t> id;              // set by seeding (0..n-1); never written
  std::vector<kernels::Vec3f> previous_position;  // kGridToParticlesAdvect: positions before advection (kPushOut)

  // --- time ---------------------------------------------------------------------------
  int step = 0;                          // Simulator::step, after kFrame
  double time = 0;                       // seconds; Simulator::step
  std::vector<kernels::Pose> solid_pose; // pose of each solid now; Simulator::step

  // --- grids of the current substep (rebuilt from the particles each substep) ----------
  // All arrays below hold topology.num_cells() values indexed block * 512 + local
  // (kernels/sparse_grid.h); face arrays store each cell's lower x, y and z face.
  kernels::SparseTopology topology;      // kTopology (particles' voxels, dilated)
  kernels::ParticleBins bins;            // kTopology (counting sort of the particles by cell)
  kernels::FaceArrays fraction;          // kSolidFractions: open face fraction in [0,1]
  kernels::FaceArrays u_solid;           // kSolidFractions: solid velocity on closed faces, m/s
  kernels::FaceFlags solid_boundary;     // kSolidFractions: closed faces next to an open cell
                                         // (kernels::solid_boundary_faces)
  kernels::FaceArrays u;                 // kParticlesToGrid, then kGravity, kViscosity,
                                         // kPressure, kExtrapolate: MAC velocity, m/s
  kernels::FaceArrays u_old;             // kParticlesToGrid: u after the transfer (FLIP delta; read,
                                         // never written, by kGridToParticlesAdvect)
  kernels::FaceArrays weight;            // kParticlesToGrid: sum of trilinear weights
  std::vector<float> phi;                // kLiquidLevelSet: liquid level set at cell centres, m
  std::vector<float> pressure;           // kPressure: p dt / (rho h), m/s (see kernels/pressure.h)
  kernels::FaceFlags valid;              // kParticlesToGrid (scratch), kPressure (projected
                                         // faces), kExtrapolate (the band)
  kernels::PressureWorkspace pressure_ws;  // kPressure: matrix, multigrid levels
  kernels::ViscositySystem viscosity_ws;   // kViscosity: stress weights, PCG vectors, multigrid
                                           // (scratch: rebuilt by every solve, kept for its buffers)

  // --- statistics -----------------------------------------------------------------------
  StepStats stats;                       // the last completed step
  std::vector<StepStats> history;        // every completed step of the pass

  std::size_t num_particles() const { return position.size(); }
  // Bytes held by the particles and grids (capacities), for the memory figures.
  std::size_t memory_bytes() const;
};

// A state with the given particles (velocities zero unless given; ids 0..n-1) and the
// solids at their step-0 poses.
FluidState make_state(const FluidModel& model, std::vector<kernels::Vec3f> positions,
                      std::vector<kernels::Vec3f> velocities = {});

// Liquid volume (m^3) from the current particle level set (state.phi): the measure the
// conservation test uses. Valid after a step.
double liquid_volume(const FluidModel& model, const FluidState& state);

}  // namespace decant::engine
