// @file viscosity_solve.h
// @brief Implicit viscosity with the full stress tensor and a traction-free free surface:
// the variational method of Batty & Bridson 2008, "Accurate viscous free surfaces for
// buckling, coiling, and rotating liquids" (SCA 2008).
//
// One implicit step of u** - u* = (dt/rho) div(mu (grad u** + grad u**^T)) is the
// minimiser over the MAC face velocities u of
//   1/2 sum_f m_f (u_f - u*_f)^2 + (dt/(rho h^2)) [ sum_c mu_c V_c sum_a (D_a u)_c^2
//                                                  + 1/2 sum_e mu_e V_e theta_e (S u)_e^2 ]
// with the normal strains D_a u = u_a(upper face) - u_a(lower face) at cell centres
// (tau_xx, tau_yy, tau_zz) and the shear strains S u = du_a/db + du_b/da (times h) at the
// edges (tau_xy on z-edges, tau_xz on y-edges, tau_yz on x-edges). V_c, V_e and the face
// masses m_f are liquid volume fractions of the control volumes, from the level set:
// V = clamp(1/2 - phi/h, 0, 1) with phi averaged to the cell, face (2 cells) or edge
// (4 cells). Stress terms vanish outside the liquid, which makes the free surface
// traction-free (rigid motions cost nothing, unlike a per-component Laplacian).
//
// Solids: a face whose open fraction is < 1/2 is a Dirichlet face at the solid's velocity
// (no-slip at the solid's own, possibly moving, velocity). The liquid level set is
// extended one cell into solid cells so that wall edges carry the full shear. Where a
// shear pair joins an unknown face to a Dirichlet face, the wall sits at theta h from the
// unknown face (theta = f_unknown + f_dirichlet - 1/2, clamped to [theta_min, 1], from
// the open fractions): the pair's difference is scaled by 1/theta and the edge's weight
// by theta (the ghost-fluid treatment of a Dirichlet wall; exact position for walls on
// grid planes, first order otherwise). The matrix A = M + K stays symmetric positive
// definite; it is solved by conjugate gradients, preconditioned by Jacobi or by a multigrid
// V-cycle on A's block diagonal (ViscosityPreconditioner).
//
// mu may vary per cell (`viscosity_cell`, e.g. transferred from particles); edges take
// the mean of their 4 cells. mu == 0 everywhere returns at once without touching u.
//
// Determinism: unknowns are numbered by block, voxel, then axis; strains are gathered,
// every dot product sums fixed chunks in a fixed order: the result does not depend on the
// thread count. Unconditionally stable: the solve never raises the kinetic energy
// sum m_f u_f^2 when the solids are at rest (A >= M in the SPD order).
//
// @code
//   kernels::ViscosityParams p{h, dt, rho, mu};
//   kernels::ViscositySystem ws;  // keep between steps: buffers are reused
//   kernels::ViscosityResult r = kernels::solve_viscosity(topo, p, phi, fraction, u_solid,
//                                                         u, {}, ws);
// @endcode
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "kernels/sparse_grid.h"
#include "kernels/stencil_multigrid.h"
#include "kernels/transfer.h"

namespace decant::kernels {

struct ViscosityParams {
  double h = 0.04;           // voxel size, m
  double dt = 0.01;          // time step, s
  double density = 1000.0;   // kg/m^3
  double viscosity = 0.0;    // dynamic viscosity mu, Pa s (used where viscosity_cell is empty)
  std::span<const float> viscosity_cell;  // optional: mu per cell (num_cells values), Pa s
  // Optional P2G weight sums per face. If given, the face masses are the particles' mass
  // on the face, m_f = weight_f / full_weight (floored), instead of the liquid fraction
  // from phi: the measure in which FLIP's grid-to-particle update sees momentum, so the
  // solve conserves the particles' linear and angular momentum, not a grid proxy of it.
  const FaceArrays* weight = nullptr;
  // Weight sum of a face inside the liquid (~ particles per cell). 0: measured, as the mean
  // weight of the faces whose two cells are deep in the liquid (phi <= -h/2); 8 if none.
  double full_weight = 0.0;
};

// kJacobi: the diagonal of A; PCG iterations grow like sqrt(stiffness), stiffness =
// 2 mu dt / (rho h^2) (a ball on a floor with a random field, tolerance 1e-6: 10 at 0.1,
// 74 at 10). kMultigrid: one V-cycle (kernels/stencil_multigrid.h) on the block diagonal
// of A (per velocity component, the normal- and shear-stress couplings of that component
// with itself, plus its mass; the cross shear d u_a/d b d u_b/d a is left out). Inside the
// liquid the two are spectrally equivalent (1/2 K_diag <= K <= 2 K_diag), so iterations
// grow only through near-rigid free-surface modes: 10 at stiffness 0.1, 20 at 1, 30 at 10
// (same test), ~100 at 1e5 (plates, where Jacobi needs thousands). kAuto takes multigrid
// from stiffness >= auto_stiffness and Jacobi below. With the dense matrix product a
// V-cycle and its set-up cost more than 4 Jacobi iterations: on the paper cup mu 0.5
// (voxel 2.97 mm, stiffness 1.13 in unsplit steps; pour bench, 650 steps, 2 threads, two
// alternating pairs) Jacobi took 24 iterations and 6.4 / 8.0 ms per step against
// multigrid's 12 iterations and 15.3 / 15.0 ms, so the switch sits at 2 (was 1), which
// keeps Jacobi's iterations bounded (~ sqrt(stiffness)) and covers the dam break's whole
// range (mu <= 5 Pa s, h >= 0.02 m: stiffness <= 0.42, <= 23 Jacobi iterations).
enum class ViscosityPreconditioner { kAuto, kJacobi, kMultigrid };

struct ViscosityOptions {
  double tolerance = 1e-6;     // relative residual |b - A x|_2 / |b|_2 (b = M u* + Dirichlet terms)
  int max_iterations = 500;
  ViscosityPreconditioner preconditioner = ViscosityPreconditioner::kAuto;
  double auto_stiffness = 2.0;   // kAuto's switch, on 2 mu dt / (rho h^2) (see above)
  double solid_threshold = 0.5;  // faces with open fraction below this are Dirichlet (solid)
  double theta_min = 0.1;      // floor of the wall distance fraction (bounds 1/theta)
  double min_mass = 1e-3;      // mass floor of unknown faces in air next to stressed liquid
  // Skip the set-up's per-cell work where a cell and its neighbours are clear of the
  // liquid (phi beyond h/2: no liquid fraction, no stress), which is most cells of the
  // blocks next to the liquid. The result is bitwise the same; false runs every cell's
  // full path (the reference the tests compare with).
  bool skip_far_cells = true;
  // The PCG iterations' matrix product on dense per-stressed-cell and per-row arrays
  // (ViscositySystem's compact strain stencils) instead of scattering the direction into
  // the block-compact grid X and reading neighbours there. The same operations in the same
  // order, so bitwise the same; false runs the grid path (the reference the tests compare).
  bool dense_product = true;
  // Start PCG from u* plus the previous solve's viscous change (u** - u*, scaled by the
  // ratio of the time steps) on the faces of blocks that both solves hold, instead of from
  // u*: in a pour the viscous change of one solve is close to the next one's, so the
  // start is nearer the solution and fewer iterations reach the same tolerance (on the
  // cup mu 0.5 the start's relative residual is 0.07-0.36 against 0.14-0.53 cold: the P2G
  // field's noise, which no earlier solve predicts, is most of it). The result differs
  // from a cold start only within the tolerance. The engine sets it (one workspace per
  // liquid, solved every step or substep); off by default so that a workspace used
  // for unrelated systems (tests, benchmarks) starts cold.
  bool warm_start = false;
};

struct ViscosityResult {
  int iterations = 0;
  double residual = 0;         // final relative residual
  std::size_t unknowns = 0;    // face velocities solved for
  bool skipped = false;        // mu == 0: nothing done
  int levels = 0;              // multigrid levels (0: Jacobi)
  double stiffness = 0;        // max 2 mu dt / (rho h^2) over the cells (kAuto decides on it)
};

// The discrete system of one solve (and the reusable buffers). build() sets it up from the
// geometry; apply() is the matrix-free product with A (or with K only) on vectors over the
// unknowns. Public so that tests can check symmetry, null space and dissipation.
class ViscositySystem {
 public:
  void build(const SparseTopology& topo, const ViscosityParams& params, std::span<const float> phi,
             const FaceArrays& fraction, const ViscosityOptions& options, bool threaded = true);

  std::size_t unknowns() const { return row_cell_.size(); }
  int row_axis(std::size_t r) const { return row_axis_[r]; }
  std::size_t row_cell(std::size_t r) const { return row_cell_[r]; }
  // Mass m_f (liquid fraction of the face's control volume, floored) of each unknown.
  const std::vector<double>& mass() const { return mass_; }
  const std::vector<double>& diagonal() const { return diag_; }
  // Dirichlet (solid) face: its velocity is the solid's, not solved for.
  bool dirichlet(int axis, std::size_t cell) const {
    const long i = loc(static_cast<long>(cell));
    return i >= 0 && kind_[static_cast<std::size_t>(axis)][static_cast<std::size_t>(i)] == 1;
  }

  // y = A x (with_mass) or y = K x (the stress part), Dirichlet faces held at 0.
  void apply(const std::vector<double>& x, std::vector<double>& y, bool with_mass, bool threaded = true);
  // (K g) restricted to the unknowns, g = `values` on Dirichlet faces and 0 elsewhere.
  void apply_dirichlet(const FaceArrays& values, std::vector<double>& y, bool threaded = true);

  // The block-diagonal preconditioner's multigrid, set up from the current build().
  void build_multigrid(bool threaded = true);
  StencilMultigrid& multigrid() { return mg_; }
  double stiffness() const { return stiffness_; }

  std::size_t memory_bytes() const;

 private:
  void strains(bool threaded);                       // X -> Tc, Te (work blocks)
  void gather(std::vector<double>& y, bool threaded);  // Tc, Te -> y (unknown rows)
  double gather_row(std::size_t r) const;             // one row of gather
  // y = K x + M x from the strains of x (gather, then the mass), returning x . y.
  double gather_with_mass_dot(const std::vector<double>& x, std::vector<double>& y, bool threaded);
  long loc(long global) const;                       // global cell -> compact index, or -1
  // The dense product (ViscosityOptions::dense_product): strains of v (n + 1 values,
  // v[n] == 0 stands for every face that is not an unknown) into tw_, then y = K v + M v
  // returning v . y. Same arithmetic as strains() + gather_with_mass_dot() on X = v.
  void build_dense(bool threaded);
  void dense_strains(const std::vector<double>& v, bool threaded);
  void dense_strains_range(const double* v, std::size_t w0, std::size_t w1);
  double dense_gather_with_mass_dot(const std::vector<double>& v, std::vector<double>& y, bool threaded);
  // apply_dirichlet on the dense stencils (the Dirichlet faces each stressed cell reads,
  // wdmask_): bitwise apply_dirichlet, without the grid's per-cell passes.
  void dense_dirichlet(const FaceArrays& values, std::vector<double>& y, bool threaded);
  double dense_row(std::size_t r) const;              // one row of the dense gather
  // X_, Tc_, Te_ sized and zeroed for the current build: the grid path only (apply,
  // apply_dirichlet, dense_product = false); the dense solve never touches them (zeroing
  // 9 doubles per cell of the relevant blocks was 0.5 ms of a 10 ms solve on the cup).
  void ensure_grid();

  // Storage is compact: only the blocks within one block of the liquid (phi < h/2) hold
  // values ("relevant" blocks, slot k at k * 512); the rest of the topology has no stress.
  const SparseTopology* topo_ = nullptr;
  std::vector<int32_t> slot_;               // global block -> slot, -1 if not relevant
  std::vector<uint32_t> rel_blocks_;        // slot -> global block
  std::vector<int32_t> slot_nbr_;           // 27 per slot: neighbouring slot or -1
  std::array<std::vector<uint8_t>, 3> kind_;  // per face: 0 free, 1 Dirichlet, 2 unknown
  std::vector<float> wc_;                   // 2 k mu_c V_c per cell, k = dt / (rho h^2)
  std::array<std::vector<float>, 3> we_;    // k mu_e V_e theta_e per edge (pairs xy, xz, yz)
  std::array<std::vector<float>, 3> ca_, cb_;  // 1/theta of the pair's first / second difference
  std::array<std::vector<double>, 3> X_, Tc_, Te_;
  std::vector<uint32_t> work_slots_;        // slots holding a nonzero stress weight
  std::vector<uint16_t> work_cells_;        // per slot (at k * 512): local cells with a weight
  std::vector<uint32_t> work_count_;        // per slot: how many
  std::vector<int32_t> work_nbr_;           // per work cell (at 6 (k * 512 + t)): compact cell + e_a, then - e_a
  // Dense product arrays. Per stressed ("work") cell w: 12 rows its strains read (the
  // cell's own a-faces, its upper a-faces, then per pair the faces below it along the other
  // axis; n: not an unknown), 10 coefficients (wc, we[3], ca[3], cb[3]) and 6 strains (Tc[3],
  // Te[3]; one more zero cell at the end). Per row: the work cells of its own cell, the cell
  // below and the two cells above along the other axes (nwork: no stress there), and the
  // shear coefficients at its cell and at those two.
  std::vector<int32_t> work_of_;            // compact cell -> work cell, or nwork
  std::vector<int32_t> wrow_;
  std::vector<float> wcoef_;
  std::vector<double> tw_;
  std::vector<int32_t> rwork_;
  std::vector<float> rcoef_;
  std::vector<uint16_t> wdmask_;            // per work cell: which of its 12 faces are Dirichlet
  std::vector<std::size_t> wstart_;         // per slot: its first work cell
  std::size_t nwork_ = 0;
  bool grid_ready_ = false;
  // Warm start (ViscosityOptions::warm_start): the last solve's u** - u* per row, each
  // row's key in its block (3 local index + axis, increasing within a slot), its slots'
  // first rows (row_start_ of that solve), its blocks (key of the block coordinate -> slot,
  // sorted) and its dt.
  std::vector<float> prev_delta_;
  std::vector<uint16_t> prev_key_;
  std::vector<uint32_t> prev_start_;
  std::vector<std::pair<uint64_t, int32_t>> prev_slot_of_;
  double prev_dt_ = 0;
  std::vector<uint8_t> row_axis_;
  std::vector<uint32_t> row_start_;         // per slot (nr + 1): its first row
  std::vector<uint32_t> row_cell_, row_loc_;  // global and compact cell of each unknown
  std::vector<int32_t> row_nbr_;            // 3 per row (compact): cell - e_a, cell + e_b1, cell + e_b2
  std::array<std::vector<int32_t>, 3> row_of_;  // per face (compact): its row, -1 if not an unknown
  std::vector<double> mass_, diag_;
  std::vector<float> phi_eff_;
  std::vector<uint8_t> solid_cell_;
  double stiffness_ = 0;                    // max over cells of 2 k mu_c (k = dt / (rho h^2))
  StencilMultigrid mg_;
  // PCG vectors.
  std::vector<double> x_, r_, z_, p_, q_, b_;
  friend ViscosityResult solve_viscosity(const SparseTopology&, const ViscosityParams&, std::span<const float>,
                                         const FaceArrays&, const FaceArrays&, FaceArrays&,
                                         const ViscosityOptions&, ViscositySystem&, bool);
};

// Solves the implicit viscous step in place: u holds u* on entry (after gravity) and u**
// on return on every unknown face (other faces are left as they were). phi: liquid level
// set at cell centres (negative inside), fraction / u_solid: open face fractions and the
// solid's velocity on each face (kernels/solids.h). Throws decant::Error on bad sizes.
ViscosityResult solve_viscosity(const SparseTopology& topo, const ViscosityParams& params,
                                std::span<const float> phi, const FaceArrays& fraction,
                                const FaceArrays& u_solid, FaceArrays& u,
                                const ViscosityOptions& options, ViscositySystem& ws,
                                bool threaded = true);

// Per-particle viscosity to cells (for a liquid whose mu varies per particle): each cell
// takes the mean mu of the particles binned in its 27-neighbourhood (`bins` from
// bin_particles, mu_particle indexed like the particles), `mu_default` where there are
// none. Gather-only: deterministic. Feed the result to ViscosityParams::viscosity_cell.
void cell_viscosity_from_particles(const SparseTopology& topo, const ParticleBins& bins,
                                   std::span<const float> mu_particle, float mu_default,
                                   std::vector<float>& mu_cell, bool threaded = true);

}  // namespace decant::kernels
