// @file transfer.h
// @brief Particle <-> MAC grid transfers on the block-sparse topology (Zhu & Bridson 2005,
// "Animating sand as a fluid": FLIP/PIC), RK2 advection, and the liquid level set from
// the particles.
//
// No atomics and no order-dependent sums, so results are bitwise identical for any thread
// count. Each block works on its own particles (ParticleBins, sorted by cell: a block's
// particles are one range) through a dense window of its faces plus a margin: G2P and
// advection read the window (gathers; each particle written once); P2G scatters into the
// block's window, then each block gathers its faces from the windows covering them, in a
// fixed (colour) order, so each face's sum has a fixed order; the level set reads
// the particles of each voxel's 27 cells.
//
// Why hand-written: OpenVDB's generic point tools were measured too slow for the per-step
// path on this machine (points::rasterizeTrilinear 21-30 ms and tools::ParticlesToLevelSet
// 135 ms for 105k particles). perf CPU samples over the dam break (105k particles, 60
// steps, 2 threads, loaded machine), before -> after the windows: G2P 3894 -> 1945,
// advection 3412 -> 1524 (plus 834 loading both kernels' windows), P2G 2717 -> 2110 (its
// window adds included), level set 1856 -> 1288.
#pragma once

#include <array>
#include <span>
#include <vector>

#include "kernels/sparse_grid.h"
#include "kernels/vec3.h"

namespace decant::kernels {

// Three arrays (x, y, z faces) of num_cells() values each.
using FaceArrays = std::array<std::vector<float>, 3>;
// Three arrays of per-face flags (0/1), same layout.
using FaceFlags = std::array<std::vector<uint8_t>, 3>;

// Cell of each particle: floor(x / h).
void particle_cells(double h, std::span<const Vec3f> pos, std::vector<Int3>& cells,
                    bool threaded = true);

// Stable counting sort of the particles by cell (ties by index); fills bins. Every
// particle's cell must be allocated in `topo` (it is, when topo was built from them).
void bin_particles(const SparseTopology& topo, double h, std::span<const Vec3f> pos,
                   std::span<const Vec3f> vel, ParticleBins& bins, bool threaded = true);
// The same with the particles' cells given (`cells` as particle_cells computed them from
// pos: the engine's topology node has them already).
void bin_particles(const SparseTopology& topo, std::span<const Int3> cells, std::span<const Vec3f> pos,
                   std::span<const Vec3f> vel, ParticleBins& bins, bool threaded = true);

// Scratch of particles_to_grid, kept across calls by the engine: one face window per block
// with particles (24 KB each).
struct P2GWorkspace {
  std::vector<float> windows;
  std::vector<int32_t> slot;     // block -> its window, -1: no particles
  std::vector<uint32_t> blocks;  // window -> its block
  std::size_t memory_bytes() const;
};

// Trilinear particle-to-face transfer: u = sum(w v) / sum(w) on faces with sum(w) > 0,
// else 0; `weight` receives sum(w). Resizes the arrays to topo.num_cells(). Without a
// workspace, one is allocated for the call.
void particles_to_grid(const SparseTopology& topo, double h, const ParticleBins& bins,
                       FaceArrays& u, FaceArrays& weight, bool threaded = true,
                       P2GWorkspace* workspace = nullptr);

// Trilinear interpolation of the MAC field at x (faces of unallocated blocks count 0).
// `hint` is the block of x or one next to it (-1: none).
Vec3f sample_faces(const SparseTopology& topo, double h, const FaceArrays& u, Vec3f x, int hint);

// FLIP/PIC blend (flip in [0,1]): v = flip (v + u_new(x) - u_old(x)) + (1 - flip) u_new(x).
// Writes grid_vel[s] = (u_old(x) + u_new(x)) / 2 for the first RK2 stage of advect_rk2, in
// bin order (s: the particle's place in bins.order), so that advection reads it in sequence.
// Reads x and v from the bins (sorted_pos, sorted_vel): `bins` must have been built from
// pos and vel as they are now (the engine bins them in the same substep).
// With `boundary` (solid_boundary_faces), a component whose stencil touches a boundary
// face of that component takes PIC, v_c = u_new,c(x): there u_old holds the particles'
// transferred velocity into the wall while u_new holds the solid's, so their difference is
// no change of the liquid's velocity; added to a particle that push-out has stopped, it
// bounces it off the wall (+3.5 m/s off the floor in the tilted-cup pour) or, on a particle
// held in place, accumulates without bound. Only the normal component is affected: the
// tangential ones stay FLIP (a full PIC next to walls damped a sheet of water spreading on
// a floor to a quarter of its width).
void grid_to_particles(const SparseTopology& topo, double h, const ParticleBins& bins,
                       const FaceArrays& u_new, const FaceArrays& u_old, float flip,
                       std::span<const Vec3f> pos, std::span<Vec3f> vel,
                       std::span<Vec3f> grid_vel, bool threaded = true,
                       const FaceFlags* boundary = nullptr);

// RK2 (midpoint) through the grid with the time-centred velocity w = (u_old + u_new) / 2
// of the substep (u_old: after P2G, u_new: after projection):
//   x += dt w(x + dt/2 w(x)),  w(x) = grid_vel (in bin order, as grid_to_particles writes it).
// Reads x from bins.sorted_pos: `bins` must have been built from pos as it is now.
// Second order in time and in space: exact for a uniform acceleration (free fall).
void advect_rk2(const SparseTopology& topo, double h, const FaceArrays& u_new,
                const FaceArrays& u_old, double dt, const ParticleBins& bins,
                std::span<const Vec3f> grid_vel, std::span<Vec3f> pos, bool threaded = true);

// G2P and RK2 advection in one pass over the blocks (the engine's node): for each particle,
// in bin order, exactly what grid_to_particles (with `boundary`), then
// set_solid_faces(*boundary, *u_solid, u_old), then advect_rk2 compute, bitwise: the
// velocity of the FLIP/PIC blend, the first RK2 stage (u_old + u_new) / 2 at x from the
// same interpolation, the midpoint, and the second stage from u_new and u_old with the
// boundary faces at the solid's velocity. Each block's windows are loaded once for both
// and there is no grid_vel array in between; u_old is only read (the boundary faces'
// values are taken from u_solid inside the windows). previous_pos (if not empty) receives
// x before the move. boundary and u_solid: both or neither (neither: no solid faces).
void grid_to_particles_advect(const SparseTopology& topo, double h, const ParticleBins& bins,
                              const FaceArrays& u_new, const FaceArrays& u_old, float flip, double dt,
                              const FaceFlags* boundary, const FaceArrays* u_solid, std::span<Vec3f> pos,
                              std::span<Vec3f> vel, std::span<Vec3f> previous_pos, bool threaded = true);

// The solid's boundary faces: closed faces (fraction == 0) with an open cell (a cell
// with any face fraction > 0) on at least one side, i.e. the faces whose normal crosses
// the solid's surface. Closed faces between two closed cells (inside the solid, e.g. the
// tangential components below a floor) are not boundary faces.
void solid_boundary_faces(const SparseTopology& topo, const FaceArrays& fraction, FaceFlags& boundary,
                          bool threaded = true);

// The solid boundary condition on the grid: every boundary face takes the solid's
// velocity, u = u_solid (its normal component: a face stores the component along its
// normal). Extrapolation fills them with the liquid's velocity, which carries particles
// into the wall (push-out then sends them back, every substep) and makes the FLIP delta
// there meaningless; with the solid's normal velocity, interpolation near a wall tends to
// no penetration (Bridson, "Fluid Simulation for Computer Graphics", 4.2) while the
// tangential components (faces inside the solid) keep their extrapolated, free-slip values.
void set_solid_faces(const FaceFlags& boundary, const FaceArrays& u_solid, FaceArrays& u,
                     bool threaded = true);

// Liquid level set at cell centres: phi = min_p |x_c - x_p| - r over the particles of
// the 27 neighbouring cells (r = radius). Cells whose 27-neighbourhood is all occupied
// get -h (they are deep inside; exact values are not needed there), cells with no
// particle in their 27-neighbourhood get +h (their true value is >= h - r > 0), and so do
// inactive cells without a look (the topology must be dilated by >= 1 voxel around the
// particles' cells, as SparseTopology::rebuild does in the engine).
void liquid_level_set(const SparseTopology& topo, double h, const ParticleBins& bins,
                      double radius, std::vector<float>& phi, bool threaded = true);

// Liquid volume from the level set: sum over active cells of clamp(1/2 - phi/h, 0, 1) h^3.
double liquid_volume(const SparseTopology& topo, double h, std::span<const float> phi);

}  // namespace decant::kernels
