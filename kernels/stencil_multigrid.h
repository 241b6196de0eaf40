// @file stencil_multigrid.h
// @brief An aggregation multigrid V-cycle for symmetric positive definite 7-point stencil
// matrices on a sparse voxel set, as a preconditioner for conjugate gradients. The
// viscosity solve (kernels/viscosity_solve.h) uses it on the block diagonal of the
// Batty & Bridson 2008 stress operator: one variable-coefficient Laplacian (plus the mass
// term) per velocity component, on that component's faces.
//
// Coarsening merges 2x2x2 rows of the same `group` (the velocity component) into one
// (piecewise-constant prolongation P, Galerkin coarse matrix P^T A P, which keeps the
// 7-point shape); the coarse correction is scaled by `coarse_scale` (< 2), the usual
// remedy for the energy that piecewise-constant aggregation loses. Smoothing is red-black
// Gauss-Seidel, forward before the coarse correction and backward after it, so the
// V-cycle is a symmetric operator (required by CG). The same scheme as the pressure
// multigrid before it was folded into this one.
//
// Determinism: colours read only the other colour, sums run in a fixed order, the
// hierarchy comes from sorted keys: the result does not depend on the thread count.
//
// Precision: the levels store float (matrix, iterate, right-hand side, residual); sums are
// taken in double (the Galerkin products of build() too) and rounded once. This is a
// preconditioner: CG needs only an SPD approximation of A^-1, and float rounding (1e-7
// relative) perturbs the V-cycle far less than the V-cycle's own error (each cycle
// reduces the error by a factor of ~0.1-0.3), while the solvers keep their matrices,
// residuals and tolerances in double. Halving the bytes per row was measured on the
// pressure solve of the dam break (see kernels/pressure.h).
//
// Used by the pressure solve (kernels/pressure.h, one group) and the viscosity solve.
//
// @code
//   kernels::StencilMultigrid mg;
//   kernels::StencilMultigrid::Level& A = mg.fine();
//   A.resize(n);  // then fill A.diag, A.off, A.nbr, A.coord, A.group
//   mg.build(threaded);
//   mg.vcycle(r, z, threaded);  // z ~ A^-1 r
// @endcode
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "kernels/sparse_grid.h"

namespace decant::kernels {

class PhaseTeam;  // kernels/parallel_phases.h

class StencilMultigrid {
 public:
  struct Level {
    std::size_t n = 0;
    std::vector<float> diag, off;   // off: 6 per row, directions -x, +x, -y, +y, -z, +z
    std::vector<int32_t> nbr;       // 6 per row: the row in that direction, -1 none
    std::vector<Int3> coord;        // grid coordinates of each row (same-direction rows 1 apart)
    std::vector<uint8_t> group;     // rows of different groups never share an aggregate
    std::vector<int32_t> red, black;             // rows by colour (x + y + z) & 1
    std::vector<int32_t> parent;                 // row of the next coarser level
    std::vector<int32_t> child_start, children;  // rows of the next finer level
    std::vector<float> x, b;
    // Sizes the row arrays for n rows (diag = off = 0, nbr = -1, group = 0), filled in
    // parallel when `threaded`.
    void resize(std::size_t rows, bool threaded = false);
    // Sizes the row arrays for n rows without writing them: for a caller that writes
    // every entry of diag, off, nbr, coord and group itself (kernels/pressure.cpp).
    void resize_unfilled(std::size_t rows);
  };

  struct Options {
    int max_levels = 12;
    std::size_t min_coarse_rows = 16;  // stop coarsening below this
    double min_reduction = 0.9;        // stop when a level keeps more than this of its rows
    double coarse_scale = 1.6;         // scaling of the coarse correction (< 2)
    int smooth = 2;                    // red-black sweeps before and after the correction
    int coarsest_sweeps = 8;           // on the coarsest level, forward then backward
    // Levels with fewer rows run serially (task overhead). Was 16384, which left the whole
    // V-cycle of the dam break's pressure (about 13k rows at voxel 0.04) on one thread; at
    // 2048 its process CPU over 60 steps on 2 threads was unchanged (medians 4.38 / 4.37 /
    // 4.30 s for 16384 / 4096 / 1024, six runs each, load 5-10) and the result is the same
    // (red-black sweeps read only the other colour).
    std::size_t serial_below = 2048;
    // Aggregates found by sorting (group, coarse coordinate) keys: the original coarsening,
    // kept as the reference the tests compare the default with (the same V-cycle, bitwise).
    bool sort_coarsening = false;
  };

  StencilMultigrid() = default;
  explicit StencilMultigrid(const Options& options) : opt_(options) {}
  void set_options(const Options& options) { opt_ = options; }

  // The finest level (the matrix to precondition): fill it, then call build().
  Level& fine();
  // Builds the coarse levels from fine(). Diagonals must be > 0.
  void build(bool threaded = true);
  // out = one V-cycle applied to in (both fine().n long; out is resized).
  void vcycle(const std::vector<double>& in, std::vector<double>& out, bool threaded = true);
  // The same V-cycle on fine().b (float, written by the caller) into fine().x: lets a
  // solver fuse the conversions into its own passes (kernels/pressure.cpp).
  void vcycle_fine(bool threaded = true);
  // The same inside a solver's run_phases region (kernels/parallel_phases.h): each level's
  // passes are phases of `team`, not parallel loops of their own (one region per CG
  // iteration instead of ~11 fork/joins per V-cycle).
  void vcycle_fine(PhaseTeam& team);

  int levels() const { return static_cast<int>(nlev_); }
  std::size_t memory_bytes() const;

 private:
  bool coarsen(std::size_t fine, bool threaded);
  bool coarsen_sorted(std::size_t fine, bool threaded);
  void coarse_matrix(std::size_t fine, bool threaded);
  void cycle(std::size_t l, PhaseTeam& team);

  Options opt_;
  std::vector<Level> levels_;
  std::size_t nlev_ = 0;
  // coarsen()'s scratch, kept so that a build allocates nothing once grown: the coarse
  // blocks (8^3 coarse cells, keyed by group and block coordinate), their occupancy masks
  // (8 words each), each mask word's first coarse row, and each fine row's coarse block
  // and local index.
  BlockHash block_index_;
  std::vector<uint64_t> block_mask_;
  std::vector<int32_t> word_start_, cursor_;
  std::vector<int32_t> row_block_;
  std::vector<uint16_t> row_local_;
};

}  // namespace decant::kernels
