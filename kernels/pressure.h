// @file pressure.h
// @brief Pressure projection: the variational pressure of Batty, Bertails & Bridson 2007
// (face fractions weight the fluxes, the solid's velocity enters through the closed part
// of each face) with a ghost-fluid free surface (Gibou et al. 2002; Enright et al. 2003)
// from the liquid level set, solved by conjugate gradients preconditioned with an
// aggregation multigrid V-cycle (kernels/stencil_multigrid.h: parallel red-black
// Gauss-Seidel smoothing, float levels).
//
// Unknowns are the cells with phi < 0. The solved quantity is q = p dt / (rho h) (a
// velocity), so that for the face between cells L (lower) and U (upper) along an axis
// u_f <- u_f - (q_U - q_L). The system per liquid cell c is
//   sum_faces w_f (q_c - q_n) = -sum_faces s_f (w_f u_f + (1 - w_f) u_solid,f)
// (s_f = +1 on the upper face, -1 on the lower one), and for an air neighbour the ghost
// value q_n = q_c (theta - 1) / theta with theta = phi_c / (phi_c - phi_n) >= theta_min.
//
// Determinism: row order is block order then voxel order; every dot product sums
// fixed-size chunks in a fixed order; smoothing is red-black (each colour reads only the
// other): the result does not depend on the thread count.
#pragma once

#include <array>
#include <bit>
#include <cstdint>
#include <vector>

#include "kernels/sparse_grid.h"
#include "kernels/stencil_multigrid.h"
#include "kernels/transfer.h"

namespace decant::kernels {

enum class Preconditioner { kMultigrid, kJacobi };

struct PressureOptions {
  double tolerance = 1e-5;       // relative residual |r|_2 / |b|_2
  int max_iterations = 1000;
  Preconditioner preconditioner = Preconditioner::kMultigrid;
  double theta_min = 0.01;       // ghost-fluid interface fraction floor
  // Faces whose open fraction is below this are updated but not marked valid, so that
  // extrapolation (extrapolate_velocity) gives them their open neighbours' velocity. Their
  // flux w u barely enters the system, so their velocity is ill-determined: next to air
  // (ghost fluid, u -= q_c / theta) such faces carried 2.5-8.5 m/s in the paper bottle
  // (voxel 3.9 mm) where the liquid moved below 0.7 m/s, extrapolation spread that into
  // the band, and particles sampling it jumped up to 11 voxels in a substep, some through
  // the walls. 0: every face with w > 0 is valid (the method as published).
  double min_valid_fraction = 0.1;
  double coarse_scale = 1.6;     // scaling of the aggregation coarse correction (< 2)
};

struct PressureResult {
  int iterations = 0;
  double residual = 0;           // final relative residual
  std::size_t unknowns = 0;
  int levels = 0;                // multigrid levels used
};

using FaceFlags = std::array<std::vector<uint8_t>, 3>;

// Reusable buffers (allocated on first use, kept between steps).
struct PressureWorkspace {
  std::size_t n = 0;                 // unknowns (liquid cells)
  std::vector<double> diag;          // the matrix's diagonal, double (CG's products); its
                                     // couplings (-w, exact in float) and neighbour rows are
                                     // the multigrid's fine level: multigrid.fine().off / nbr
  std::vector<uint64_t> liquid;      // 8 words per block: bit l of word w = cell w * 64 + l is liquid
  std::vector<int32_t> word_row;     // 8 per block: the row of the word's first liquid cell
  std::vector<uint32_t> block_row;   // num_blocks + 1: the first row of each block
  std::vector<int64_t> row_cell;     // row -> cell
  std::vector<double> rhs, x, r, z, p, Ap;
  StencilMultigrid multigrid;        // the preconditioner: a float copy of the matrix and its coarse levels
  std::size_t memory_bytes() const;
  // The row of a cell, -1 outside the liquid.
  int32_t row_of(std::size_t cell) const {
    const std::size_t w = cell >> 6;
    const uint64_t m = liquid[w], bit = uint64_t{1} << (cell & 63);
    return m & bit ? word_row[w] + std::popcount(m & (bit - 1)) : -1;
  }
};
// Projects u (in place) to be divergence-free on the liquid cells. Writes q for every
// cell (0 outside the liquid) into `pressure` and marks in `valid` the faces whose
// velocity the projection determined (fraction > 0, next to a liquid cell).
PressureResult project(const SparseTopology& topo, const std::vector<float>& phi,
                       const FaceArrays& fraction, const FaceArrays& u_solid, FaceArrays& u,
                       std::vector<float>& pressure, FaceFlags& valid,
                       const PressureOptions& options, PressureWorkspace& ws,
                       bool threaded = true);

// Extrapolates u from valid faces into the others, `layers` times: each invalid face
// with valid face neighbours (same component, 6-neighbourhood) takes their mean and
// becomes valid. Gather-only (reads the previous layer's flags): deterministic.
void extrapolate_velocity(const SparseTopology& topo, FaceArrays& u, FaceFlags& valid, int layers,
                          bool threaded = true);

// The divergence sum_faces s_f (w_f u_f + (1 - w_f) u_solid,f) of every liquid cell
// (phi < 0), in velocity units (times h^2 / h^3 = 1/h for 1/s). For tests and stats.
std::vector<double> liquid_divergence(const SparseTopology& topo, const std::vector<float>& phi,
                                      const FaceArrays& fraction, const FaceArrays& u_solid,
                                      const FaceArrays& u);

}  // namespace decant::kernels
