#include "kernels/viscosity_solve.h"

#include "kernels/parallel_range.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <bit>
#include <cmath>

#include "kernels/det_sum.h"
#include "kernels/error.h"
#include "kernels/parallel_phases.h"

namespace decant::kernels {
namespace {

constexpr std::size_t kNc = kBlockVoxels;

// Global index of the cell at offset (d[0], d[1], d[2]) in {-1,0,1}^3 from local cell l of
// block b, or -1 if that block is not allocated.
inline long offset_cell(const SparseTopology& t, std::size_t b, Int3 l, int dx, int dy, int dz) {
  const int x = l.x + dx, y = l.y + dy, z = l.z + dz;
  const int bx = x >> 3, by = y >> 3, bz = z >> 3;  // -1, 0 or 1
  if ((bx | by | bz) == 0) return static_cast<long>(b * kNc) + local_index(x, y, z);
  const int nb = t.neighbour(b, bx, by, bz);
  return nb < 0 ? -1 : static_cast<long>(nb) * kBlockVoxels + local_index(x, y, z);
}
inline long step(const SparseTopology& t, std::size_t b, Int3 l, int axis, int sign) {
  int d[3] = {0, 0, 0};
  d[axis] = sign;
  return offset_cell(t, b, l, d[0], d[1], d[2]);
}

// Pairs of an edge: 0 = (x,y) on z-edges, 1 = (x,z) on y-edges, 2 = (y,z) on x-edges.
constexpr int kAlpha[3] = {0, 0, 1};
constexpr int kBeta[3] = {1, 2, 2};
constexpr int pair_of(int a, int b) { return a + b - 1; }  // a != b
// Compact-index step of one cell along x, y, z inside a block (local_index).
constexpr std::size_t kStride[3] = {64, 8, 1};

inline double liquid_fraction(double phi, double h) { return std::clamp(0.5 - phi / h, 0.0, 1.0); }

// The same offset in the compact storage: slot k, local cell l, offset in {-1,0,1}^3.
inline long offset_slot(const std::vector<int32_t>& slot_nbr, std::size_t k, Int3 l, int dx, int dy, int dz) {
  const int x = l.x + dx, y = l.y + dy, z = l.z + dz;
  const int bx = x >> 3, by = y >> 3, bz = z >> 3;
  if ((bx | by | bz) == 0) return static_cast<long>(k * kNc) + local_index(x, y, z);
  const int s = slot_nbr[k * 27 + static_cast<std::size_t>((bx + 1) * 9 + (by + 1) * 3 + (bz + 1))];
  return s < 0 ? -1 : static_cast<long>(s) * kBlockVoxels + local_index(x, y, z);
}
inline long step_slot(const std::vector<int32_t>& slot_nbr, std::size_t k, Int3 l, int axis, int sign) {
  int d[3] = {0, 0, 0};
  d[axis] = sign;
  return offset_slot(slot_nbr, k, l, d[0], d[1], d[2]);
}

// Global cell -> compact index, or -1 (ViscositySystem::loc). build() calls it per cell
// and stencil point: as a member of a shared library it would be called through the PLT
// (not inlined: 4.6% of a solve's profile at 0.04 m), so build() uses this internal copy.
inline long compact(const std::vector<int32_t>& slot, long global) {
  if (global < 0) return -1;
  const int32_t s = slot[static_cast<std::size_t>(global) / kNc];
  return s < 0 ? -1 : static_cast<long>(s) * kBlockVoxels + (global % kBlockVoxels);
}

// A set of cells of one block as 8 words: word x holds bit 8 y + z of cell (x, y, z), so
// a cell's bit is its local_index. The set-up's steps 3-5 visit only the cells such masks
// name (the cells near the liquid, dilated by each step's stencil) instead of all 512.
using CellMask = std::array<uint64_t, 8>;
constexpr CellMask kNoCells{};
constexpr CellMask kAllCells{~0ull, ~0ull, ~0ull, ~0ull, ~0ull, ~0ull, ~0ull, ~0ull};
constexpr uint64_t kZ0 = 0x0101010101010101ull, kZ7 = 0x8080808080808080ull;  // cells at z = 0 / z = 7
// The cells whose neighbour one step down `axis` is in m (this block) or in lo (the block
// below along axis; kNoCells if there is none).
inline CellMask from_below(const CellMask& m, const CellMask& lo, int axis) {
  CellMask r;
  for (int x = 0; x < 8; ++x) {
    const std::size_t ux = static_cast<std::size_t>(x);
    if (axis == 0) r[ux] = x > 0 ? m[ux - 1] : lo[7];
    else if (axis == 1) r[ux] = (m[ux] << 8) | (lo[ux] >> 56);
    else r[ux] = ((m[ux] << 1) & ~kZ0) | ((lo[ux] >> 7) & kZ0);
  }
  return r;
}
// The cells whose neighbour one step up `axis` is in m or in hi (the block above).
inline CellMask from_above(const CellMask& m, const CellMask& hi, int axis) {
  CellMask r;
  for (int x = 0; x < 8; ++x) {
    const std::size_t ux = static_cast<std::size_t>(x);
    if (axis == 0) r[ux] = x < 7 ? m[ux + 1] : hi[0];
    else if (axis == 1) r[ux] = (m[ux] >> 8) | (hi[ux] << 56);
    else r[ux] = ((m[ux] >> 1) & ~kZ7) | ((hi[ux] << 7) & kZ7);
  }
  return r;
}
inline CellMask operator|(const CellMask& a, const CellMask& b) {
  CellMask r;
  for (std::size_t x = 0; x < 8; ++x) r[x] = a[x] | b[x];
  return r;
}
// f(l) for every cell l of the mask, in increasing l (the order of the full loops).
template <class F>
inline void for_each_cell(const CellMask& m, F&& f) {
  for (int x = 0; x < 8; ++x)
    for (uint64_t w = m[static_cast<std::size_t>(x)]; w != 0; w &= w - 1) f(x * 64 + std::countr_zero(w));
}
inline void add_cell(CellMask& m, int l) { m[static_cast<std::size_t>(l >> 6)] |= 1ull << (l & 63); }

}  // namespace

long ViscositySystem::loc(long global) const { return compact(slot_, global); }

std::size_t ViscositySystem::memory_bytes() const {
  std::size_t s = (wc_.capacity() + phi_eff_.capacity()) * 4 + solid_cell_.capacity() + work_slots_.capacity() * 4 +
                  work_cells_.capacity() * 2 + work_nbr_.capacity() * 4 + work_count_.capacity() * 4 +
                  (slot_.capacity() + rel_blocks_.capacity() + slot_nbr_.capacity()) * 4;
  for (std::size_t k = 0; k < 3; ++k)
    s += kind_[k].capacity() + (X_[k].capacity() + Tc_[k].capacity() + Te_[k].capacity()) * 8 +
         (we_[k].capacity() + ca_[k].capacity() + cb_[k].capacity()) * 4;
  s += row_axis_.capacity() + (row_cell_.capacity() + row_loc_.capacity() + row_nbr_.capacity()) * 4 +
       (mass_.capacity() + diag_.capacity() + x_.capacity() + r_.capacity() + z_.capacity() + p_.capacity() +
        q_.capacity() + b_.capacity()) * 8;
  for (std::size_t a = 0; a < 3; ++a) s += row_of_[a].capacity() * 4;
  s += prev_delta_.capacity() * 4 + prev_key_.capacity() * 2 + (prev_start_.capacity() + row_start_.capacity()) * 4;
  s += prev_slot_of_.capacity() * sizeof(prev_slot_of_[0]);
  s += (work_of_.capacity() + wrow_.capacity() + wcoef_.capacity() + rwork_.capacity() + rcoef_.capacity()) * 4 +
       tw_.capacity() * 8 + wdmask_.capacity() * 2 + wstart_.capacity() * sizeof(std::size_t);
  return s + mg_.memory_bytes();
}

void ViscositySystem::build(const SparseTopology& topo, const ViscosityParams& prm, std::span<const float> phi,
                            const FaceArrays& fraction, const ViscosityOptions& opt, bool threaded) {
  const std::size_t nb = topo.num_blocks(), nc = topo.num_cells();
  DECANT_CHECK(phi.size() == nc && fraction[0].size() == nc && fraction[1].size() == nc && fraction[2].size() == nc,
               "solve_viscosity: expected arrays of ", nc, " cells, got phi ", phi.size(), ", fraction ",
               fraction[0].size());
  DECANT_CHECK(prm.viscosity_cell.empty() || prm.viscosity_cell.size() == nc,
               "solve_viscosity: viscosity_cell must be empty or hold ", nc, " values, got ", prm.viscosity_cell.size());
  DECANT_CHECK(!prm.weight || ((*prm.weight)[0].size() == nc && (*prm.weight)[1].size() == nc && (*prm.weight)[2].size() == nc),
               "solve_viscosity: expected face weights for ", nc, " cells");
  DECANT_CHECK(prm.h > 0 && prm.dt >= 0 && prm.density > 0 && prm.full_weight >= 0,
               "solve_viscosity: expected h > 0, dt >= 0, density > 0, full_weight >= 0, got h ", prm.h, ", dt ", prm.dt,
               ", density ", prm.density, ", full_weight ", prm.full_weight);
  topo_ = &topo;
  const double h = prm.h, kappa = prm.dt / (prm.density * h * h);
  const float thr = static_cast<float>(opt.solid_threshold);
  auto mu = [&](long g) {
    return prm.viscosity_cell.empty() ? prm.viscosity : static_cast<double>(prm.viscosity_cell[static_cast<std::size_t>(g)]);
  };
  {
    double mu_max = prm.viscosity;
    if (!prm.viscosity_cell.empty())
      mu_max = *std::max_element(prm.viscosity_cell.begin(), prm.viscosity_cell.end());
    stiffness_ = 2.0 * kappa * std::max(mu_max, 0.0);
  }

  // 0. Relevant blocks: within one block of a cell with phi < h/2 (stress weights vanish
  // elsewhere; the solid extension of phi reaches one cell).
  std::vector<uint8_t> near(nb, 0);
  for_range(nb, 8, threaded, [&](std::size_t b0, std::size_t b1) {
    for (std::size_t b = b0; b < b1; ++b) {
      const float* ph = phi.data() + b * kNc;
      bool any = false;
      for (std::size_t l = 0; l < kNc && !any; ++l) any = ph[l] < 0.5 * h;
      near[b] = any ? 1 : 0;
    }
  });
  slot_.assign(nb, -1);
  rel_blocks_.clear();
  for (std::size_t b = 0; b < nb; ++b) {
    bool rel = near[b] != 0;
    for (int d = 0; d < 27 && !rel; ++d) {
      const int n = topo.neighbour(b, d / 9 - 1, (d / 3) % 3 - 1, d % 3 - 1);
      rel = n >= 0 && near[static_cast<std::size_t>(n)];
    }
    if (rel) {
      slot_[b] = static_cast<int32_t>(rel_blocks_.size());
      rel_blocks_.push_back(static_cast<uint32_t>(b));
    }
  }
  const std::size_t nr = rel_blocks_.size(), ncr = nr * kNc;
  slot_nbr_.resize(nr * 27);
  for (std::size_t k = 0; k < nr; ++k)
    for (int d = 0; d < 27; ++d) {
      const int n = topo.neighbour(rel_blocks_[k], d / 9 - 1, (d / 3) % 3 - 1, d % 3 - 1);
      slot_nbr_[k * 27 + static_cast<std::size_t>(d)] = n < 0 ? -1 : slot_[static_cast<std::size_t>(n)];
    }
  solid_cell_.resize(ncr);
  phi_eff_.resize(ncr);
  wc_.resize(ncr);
  for (std::size_t a = 0; a < 3; ++a) {
    kind_[a].resize(ncr);
    we_[a].resize(ncr);
    ca_[a].resize(ncr);
    cb_[a].resize(ncr);
    row_of_[a].assign(ncr, -1);
  }
  grid_ready_ = false;  // X_, Tc_, Te_: only the grid path reads them (ensure_grid)
  work_cells_.resize(ncr);
  work_nbr_.resize(6 * ncr);
  work_count_.assign(nr, 0);
  // 1. Solid cells (mean open fraction of the six faces < 1/2) and Dirichlet faces.
  for_range(nr, 2, threaded, [&](std::size_t k0, std::size_t k1) {
    for (std::size_t k = k0; k < k1; ++k) {
      const std::size_t b = rel_blocks_[k];
      for (int l = 0; l < kBlockVoxels; ++l) {
        const std::size_t c = b * kNc + static_cast<std::size_t>(l), i = k * kNc + static_cast<std::size_t>(l);
        const Int3 lc = local_coord(l);
        float sum = 0;
        for (int a = 0; a < 3; ++a) {
          const std::size_t ax = static_cast<std::size_t>(a);
          const long up = step(topo, b, lc, a, 1);
          sum += fraction[ax][c] + (up >= 0 ? fraction[ax][static_cast<std::size_t>(up)] : 1.0f);
          kind_[ax][i] = fraction[ax][c] < thr ? 1 : 0;
        }
        solid_cell_[i] = sum < 3.0f ? 1 : 0;
      }
    }
  });
  // Cells at least this far from the liquid (phi_eff) carry no liquid fraction, nor do
  // the faces and edges whose cells all are (skip_far_cells).
  const float far = static_cast<float>(0.5 * h * (1 + 1e-5));
  // Per slot: every cell at least `far` from the liquid (most relevant blocks of a pour:
  // the one-block margin around the liquid's blocks).
  std::vector<uint8_t> far_blk(nr, 0);
  // Per slot: the cells not at least `far` from the liquid (phi_eff < far or NaN).
  std::vector<CellMask> near_cells(nr);
  // 2. The liquid level set extended one cell into the solid: a solid cell takes the
  // smallest phi of its non-solid face neighbours (so wall edges count as liquid).
  for_range(nr, 2, threaded, [&](std::size_t k0, std::size_t k1) {
    for (std::size_t k = k0; k < k1; ++k) {
      const std::size_t b = rel_blocks_[k];
      bool all_far = true;
      for (int l = 0; l < kBlockVoxels; ++l) {
        const std::size_t c = b * kNc + static_cast<std::size_t>(l), i = k * kNc + static_cast<std::size_t>(l);
        float v = phi[c];
        if (solid_cell_[i]) {
          const Int3 lc = local_coord(l);
          for (int a = 0; a < 3; ++a)
            for (int sg = -1; sg <= 1; sg += 2) {
              const long ng = step(topo, b, lc, a, sg), ni = compact(slot_, ng);
              if (ni >= 0 && !solid_cell_[static_cast<std::size_t>(ni)]) v = std::min(v, phi[static_cast<std::size_t>(ng)]);
            }
        }
        phi_eff_[i] = v;
        all_far = all_far && v >= far;
        if (!(v >= far)) add_cell(near_cells[k], l);
      }
      far_blk[k] = all_far ? 1 : 0;
    }
  });
  auto pe = [&](long i) { return i >= 0 ? static_cast<double>(phi_eff_[static_cast<std::size_t>(i)]) : h; };
  // 3. Stress weights of cells and edges, wall distance fractions, work slots.
  std::vector<uint8_t> work(nr, 0);
  // A cell is clear when it is clear of the liquid and without stress (phi_eff >= far,
  // wc = we = 0): a face can be an unknown only beside a cell that is not (step 4).
  // Per slot: every cell clear (no unknown face in the slot unless a face neighbour has
  // a cell that is not, step 4).
  std::vector<uint8_t> all_clear(nr, 0);
  // Per slot: the cells that are not clear (step 4 dilates them by its stencil).
  std::vector<CellMask> busy_cells(nr);
  // The mask of a neighbouring slot (slot_nbr_ index d), no cells if there is none.
  auto nbr_mask = [&](const std::vector<CellMask>& masks, std::size_t k, int d) -> const CellMask& {
    const int32_t sn = slot_nbr_[k * 27 + static_cast<std::size_t>(d)];
    return sn < 0 ? kNoCells : masks[static_cast<std::size_t>(sn)];
  };
  for_range(nr, 2, threaded, [&](std::size_t k0, std::size_t k1) {
    for (std::size_t k = k0; k < k1; ++k) {
      const std::size_t b = rel_blocks_[k];
      // Only a cell with a near cell among itself and its lower neighbours (the other three
      // cells of its edges: -x, -y, -z, -x-y, -x-z, -y-z, slots at slot_nbr_ 4, 10, 12, 1, 3,
      // 9 across the block's faces) can have a liquid fraction or stress; every other cell
      // takes the values the per-cell path below writes there (wc = 2 k mu 0 = 0 for mu >=
      // 0, we = 0, 1/theta = 1, clear), at memset speed. Cup pour, 2 threads: the per-cell
      // walk over every cell of the blocks that are not far took 4.5% of the pass's CPU
      // (perf, 700 steps), most of it on cells of air.
      CellMask cells = kAllCells;  // the full path (skip_far_cells off): every cell
      if (opt.skip_far_cells) {
        const auto o = static_cast<std::ptrdiff_t>(k * kNc), e = o + static_cast<std::ptrdiff_t>(kNc);
        std::fill(wc_.begin() + o, wc_.begin() + e, 0.0f);
        for (std::size_t pk = 0; pk < 3; ++pk) {
          std::fill(we_[pk].begin() + o, we_[pk].begin() + e, 0.0f);
          std::fill(ca_[pk].begin() + o, ca_[pk].begin() + e, 1.0f);
          std::fill(cb_[pk].begin() + o, cb_[pk].begin() + e, 1.0f);
        }
        const CellMask& m = near_cells[k];
        const CellMask &mx = nbr_mask(near_cells, k, 4), &my = nbr_mask(near_cells, k, 10),
                       &mz = nbr_mask(near_cells, k, 12);
        const CellMask ym = from_below(m, my, 1), zm = from_below(m, mz, 2);
        cells = m | from_below(m, mx, 0) | ym | zm |
                from_below(ym, from_below(mx, nbr_mask(near_cells, k, 1), 1), 0) |   // -x-y
                from_below(zm, from_below(mx, nbr_mask(near_cells, k, 3), 2), 0) |   // -x-z
                from_below(zm, from_below(my, nbr_mask(near_cells, k, 9), 2), 1);    // -y-z
      }
      bool any = false;
      for_each_cell(cells, [&](int l) {
        const std::size_t c = b * kNc + static_cast<std::size_t>(l), i = k * kNc + static_cast<std::size_t>(l);
        const Int3 lc = local_coord(l);
        const int lcs[3] = {lc.x, lc.y, lc.z};
        const double vc = liquid_fraction(pe(static_cast<long>(i)), h);
        wc_[i] = static_cast<float>(2.0 * kappa * mu(static_cast<long>(c)) * vc);
        any = any || wc_[i] > 0;
        for (int p = 0; p < 3; ++p) {
          const std::size_t pk = static_cast<std::size_t>(p);
          we_[pk][i] = 0.0f;
          ca_[pk][i] = 1.0f;
          cb_[pk][i] = 1.0f;
          const int al = kAlpha[p], be = kBeta[p];
          // An edge whose four cells are all beyond h/2 of the liquid has no volume (ve =
          // 0 below, exactly: the margin keeps the rounded mean above h/2): within the
          // block that is four loads, not three neighbour lookups (most cells of the
          // relevant blocks are air).
          int da[3] = {0, 0, 0}, db[3] = {0, 0, 0};
          da[al] = -1;
          db[be] = -1;
          if (opt.skip_far_cells) {
            if (lcs[al] > 0 && lcs[be] > 0) {
              const std::size_t sa = kStride[al], sb = kStride[be];
              if (phi_eff_[i] >= far && phi_eff_[i - sa] >= far && phi_eff_[i - sb] >= far && phi_eff_[i - sa - sb] >= far)
                continue;
            } else if (phi_eff_[i] >= far) {  // on the block's lower faces: the same test through slot_nbr_
              // (pe of a cell outside the relevant blocks is h >= far, as the path below takes it)
              const long jA = offset_slot(slot_nbr_, k, lc, da[0], da[1], da[2]);
              const long jB = offset_slot(slot_nbr_, k, lc, db[0], db[1], db[2]);
              const long jAB = offset_slot(slot_nbr_, k, lc, da[0] + db[0], da[1] + db[1], da[2] + db[2]);
              if (pe(jA) >= far && pe(jB) >= far && pe(jAB) >= far) continue;
            }
          }
          const long gA = offset_cell(topo, b, lc, da[0], da[1], da[2]);                          // c - e_alpha
          const long gB = offset_cell(topo, b, lc, db[0], db[1], db[2]);                          // c - e_beta
          const long gAB = offset_cell(topo, b, lc, da[0] + db[0], da[1] + db[1], da[2] + db[2]);  // both
          const long iA = compact(slot_, gA), iB = compact(slot_, gB), iAB = compact(slot_, gAB);
          const double ve = liquid_fraction(0.25 * (pe(static_cast<long>(i)) + pe(iA) + pe(iB) + pe(iAB)), h);
          if (ve <= 0) continue;
          double m = mu(static_cast<long>(c));
          int nm = 1;
          for (long g : {gA, gB, gAB})
            if (g >= 0) {
              m += mu(g);
              ++nm;
            }
          m /= nm;
          // theta of a pair (P on the + side, Q on the - side): wall distance / h.
          auto theta = [&](int axis, long gQ, long iQ) {
            const std::size_t ax = static_cast<std::size_t>(axis);
            const bool dP = kind_[ax][i] == 1;
            const bool dQ = iQ < 0 || kind_[ax][static_cast<std::size_t>(iQ)] == 1;
            if (dP == dQ) return 1.0;
            const double fP = fraction[ax][c];
            const double fQ = gQ < 0 ? 1.0 : static_cast<double>(fraction[ax][static_cast<std::size_t>(gQ)]);
            return std::clamp(fP + fQ - 0.5, opt.theta_min, 1.0);
          };
          const double ta = theta(al, gB, iB), tb = theta(be, gA, iA);
          we_[pk][i] = static_cast<float>(kappa * m * ve * std::min(ta, tb));
          ca_[pk][i] = static_cast<float>(1.0 / ta);
          cb_[pk][i] = static_cast<float>(1.0 / tb);
          any = any || we_[pk][i] > 0;
        }
      });
      work[k] = any ? 1 : 0;
      // The cells with a nonzero weight, the only ones whose strains are not 0: a block near
      // the liquid is mostly air, and strains() runs every PCG iteration (bottle pour at
      // 27k particles: ~4k liquid cells among ~50k cells of the relevant blocks).
      uint32_t nw = 0;
      bool every_clear = true;
      CellMask busy{};
      for_each_cell(cells, [&](int l) {  // the other cells are clear, without stress
        const std::size_t i = k * kNc + static_cast<std::size_t>(l);
        const bool stressed = wc_[i] > 0 || we_[0][i] > 0 || we_[1][i] > 0 || we_[2][i] > 0;
        const bool clear = !stressed && phi_eff_[i] >= far;
        every_clear = every_clear && clear;
        if (!clear) add_cell(busy, l);
        if (!stressed) return;
        // The strains' neighbours, looked up once here instead of in every PCG iteration.
        const Int3 lc = local_coord(l);
        const std::size_t w = k * kNc + nw;
        for (int a = 0; a < 3; ++a) {
          work_nbr_[6 * w + static_cast<std::size_t>(a)] = static_cast<int32_t>(step_slot(slot_nbr_, k, lc, a, 1));
          work_nbr_[6 * w + 3 + static_cast<std::size_t>(a)] = static_cast<int32_t>(step_slot(slot_nbr_, k, lc, a, -1));
        }
        work_cells_[k * kNc + nw++] = static_cast<uint16_t>(l);
      });
      work_count_[k] = nw;
      all_clear[k] = every_clear ? 1 : 0;
      busy_cells[k] = busy;
    }
  });
  work_slots_.clear();
  for (std::size_t k = 0; k < nr; ++k)
    if (work[k]) work_slots_.push_back(static_cast<uint32_t>(k));
  // The weight of a full face (particles' mass per face volume), for masses from weights.
  double full_weight = prm.full_weight;
  if (prm.weight && full_weight <= 0) {
    std::vector<double> wsum(nr, 0.0), wcount(nr, 0.0);
    for_range(nr, 2, threaded, [&](std::size_t k0, std::size_t k1) {
      for (std::size_t k = k0; k < k1; ++k) {
        if (far_blk[k]) continue;  // no cell at phi_eff <= -h/2
        const std::size_t b = rel_blocks_[k];
        // Cells at phi_eff <= -h/2 are near cells: the same cells in the same order.
        for_each_cell(opt.skip_far_cells ? near_cells[k] : kAllCells, [&](int l) {
          const std::size_t c = b * kNc + static_cast<std::size_t>(l), i = k * kNc + static_cast<std::size_t>(l);
          if (!(phi_eff_[i] <= -0.5 * h)) return;
          const Int3 lc = local_coord(l);
          for (int a = 0; a < 3; ++a) {
            const long lo = step_slot(slot_nbr_, k, lc, a, -1);
            if (lo < 0 || !(phi_eff_[static_cast<std::size_t>(lo)] <= -0.5 * h) || kind_[static_cast<std::size_t>(a)][i] == 1) continue;
            wsum[k] += (*prm.weight)[static_cast<std::size_t>(a)][c];
            wcount[k] += 1;
          }
        });
      }
    });
    double sw = 0, sc = 0;
    for (std::size_t k = 0; k < nr; ++k) {
      sw += wsum[k];
      sc += wcount[k];
    }
    full_weight = sc > 0 && sw > 0 ? sw / sc : 8.0;
  }
  // 4. Unknowns: open faces with liquid mass or a stressed control volume beside them,
  // numbered by block, voxel, axis.
  std::vector<uint32_t> count(nr + 1, 0);
  // Per slot: the cells with an unknown face (step 5 numbers their faces).
  std::vector<CellMask> unknown_cells(nr);
  for_range(nr, 2, threaded, [&](std::size_t k0, std::size_t k1) {
    for (std::size_t k = k0; k < k1; ++k) {
      uint32_t n = 0;
      CellMask found{};
      // The per-cell test below at block scale: a face of this slot reads cells of the
      // slot and of its face neighbours only (i - e_a, i + e_b).
      auto clear_at = [&](int d) {
        const int32_t sn = slot_nbr_[k * 27 + static_cast<std::size_t>(d)];
        return sn < 0 || all_clear[static_cast<std::size_t>(sn)] != 0;
      };
      if (opt.skip_far_cells && all_clear[k] && clear_at(4) && clear_at(22) && clear_at(10) && clear_at(16) &&
          clear_at(12) && clear_at(14)) {
        count[k + 1] = 0;
        continue;
      }
      // A face (i, a) is an unknown only through a liquid fraction or stress at i, at i -
      // e_a or at i + e_b (the tests below): none of them where the cell and its six
      // neighbours are clear (a cell outside the relevant blocks counts as clear: pe = h,
      // no weights). So only the busy cells dilated by the 6-neighbourhood (across the
      // block's faces: slots at slot_nbr_ 4, 22, 10, 16, 12, 14) take the test.
      CellMask cells = kAllCells;
      if (opt.skip_far_cells) {
        const CellMask& m = busy_cells[k];
        cells = m | from_below(m, nbr_mask(busy_cells, k, 4), 0) | from_above(m, nbr_mask(busy_cells, k, 22), 0) |
                from_below(m, nbr_mask(busy_cells, k, 10), 1) | from_above(m, nbr_mask(busy_cells, k, 16), 1) |
                from_below(m, nbr_mask(busy_cells, k, 12), 2) | from_above(m, nbr_mask(busy_cells, k, 14), 2);
      }
      for_each_cell(cells, [&](int l) {
        const std::size_t i = k * kNc + static_cast<std::size_t>(l);
        const Int3 lc = local_coord(l);
        for (int a = 0; a < 3; ++a) {
          const std::size_t ax = static_cast<std::size_t>(a);
          if (kind_[ax][i] == 1) continue;
          const long lo = step_slot(slot_nbr_, k, lc, a, -1);
          bool unknown = liquid_fraction(0.5 * (pe(lo) + pe(static_cast<long>(i))), h) > 0 || wc_[i] > 0 ||
                         (lo >= 0 && wc_[static_cast<std::size_t>(lo)] > 0);
          for (int bb = 0; bb < 3 && !unknown; ++bb) {
            if (bb == a) continue;
            const std::size_t p = static_cast<std::size_t>(pair_of(a, bb));
            const long up = step_slot(slot_nbr_, k, lc, bb, 1);
            unknown = we_[p][i] > 0 || (up >= 0 && we_[p][static_cast<std::size_t>(up)] > 0);
          }
          if (unknown) {
            kind_[ax][i] = 2;
            ++n;
            add_cell(found, l);
          }
        }
      });
      unknown_cells[k] = found;
      count[k + 1] = n;
    }
  });
  for (std::size_t k = 0; k < nr; ++k) count[k + 1] += count[k];
  const std::size_t n = count[nr];
  row_start_ = count;
  row_axis_.resize(n);
  row_cell_.resize(n);
  row_loc_.resize(n);
  row_nbr_.resize(3 * n);
  mass_.resize(n);
  diag_.resize(n);
  for_range(nr, 2, threaded, [&](std::size_t k0, std::size_t k1) {
    for (std::size_t k = k0; k < k1; ++k) {
      const std::size_t b = rel_blocks_[k];
      std::size_t r = count[k];
      if (r == count[k + 1]) continue;  // no unknown in this slot
      // The cells step 4 found an unknown face in, in increasing order: the same rows.
      for_each_cell(opt.skip_far_cells ? unknown_cells[k] : kAllCells, [&](int l) {
        const std::size_t c = b * kNc + static_cast<std::size_t>(l), i = k * kNc + static_cast<std::size_t>(l);
        const Int3 lc = local_coord(l);
        for (int a = 0; a < 3; ++a) {
          const std::size_t ax = static_cast<std::size_t>(a);
          if (kind_[ax][i] != 2) continue;
          row_axis_[r] = static_cast<uint8_t>(a);
          row_cell_[r] = static_cast<uint32_t>(c);
          row_loc_[r] = static_cast<uint32_t>(i);
          row_of_[ax][i] = static_cast<int32_t>(r);
          const long lo = step_slot(slot_nbr_, k, lc, a, -1);
          row_nbr_[3 * r] = static_cast<int32_t>(lo);
          const double vf = liquid_fraction(0.5 * (pe(lo) + pe(static_cast<long>(i))), h);
          const double m = prm.weight ? (*prm.weight)[ax][c] / full_weight : vf;
          double d = std::max(m, opt.min_mass);
          mass_[r] = d;
          d += wc_[i] + (lo >= 0 ? wc_[static_cast<std::size_t>(lo)] : 0.0f);
          int sl = 1;
          for (int bb = 0; bb < 3; ++bb) {
            if (bb == a) continue;
            const std::size_t p = static_cast<std::size_t>(pair_of(a, bb));
            const std::vector<float>& coef = a < bb ? ca_[p] : cb_[p];
            const long up = step_slot(slot_nbr_, k, lc, bb, 1);
            row_nbr_[3 * r + static_cast<std::size_t>(sl++)] = static_cast<int32_t>(up);
            d += static_cast<double>(coef[i]) * coef[i] * we_[p][i];
            if (up >= 0) {
              const std::size_t u = static_cast<std::size_t>(up);
              d += static_cast<double>(coef[u]) * coef[u] * we_[p][u];
            }
          }
          diag_[r] = d;
          ++r;
        }
      });
    }
  });
  if (opt.dense_product) build_dense(threaded);
}

// The dense product's stencils (see the header), from the grid's: every value the grid
// path reads, looked up once per build instead of through X and the compact strain grids
// every iteration (cup pour at voxel 3 mm: ~27k unknowns and ~25k stressed cells among
// ~100k cells of the relevant blocks; the grid path's working set is several times the
// dense one's).
void ViscositySystem::build_dense(bool threaded) {
  const std::size_t nr = rel_blocks_.size(), ncr = nr * kNc, n = unknowns();
  std::vector<std::size_t>& wstart = wstart_;
  wstart.assign(nr + 1, 0);
  for (std::size_t k = 0; k < nr; ++k) wstart[k + 1] = wstart[k] + work_count_[k];
  nwork_ = wstart[nr];
  const int32_t zw = static_cast<int32_t>(nwork_), zr = static_cast<int32_t>(n);
  work_of_.resize(ncr);
  wrow_.resize(12 * nwork_);
  wcoef_.resize(10 * nwork_);
  tw_.assign(6 * (nwork_ + 1), 0.0);
  rwork_.resize(4 * n);
  rcoef_.resize(4 * n);
  wdmask_.resize(nwork_);
  for_range(nr, 2, threaded, [&](std::size_t k0, std::size_t k1) {
    for (std::size_t k = k0; k < k1; ++k) {
      std::fill(work_of_.begin() + static_cast<std::ptrdiff_t>(k * kNc),
                work_of_.begin() + static_cast<std::ptrdiff_t>((k + 1) * kNc), zw);
      for (uint32_t t = 0; t < work_count_[k]; ++t)
        work_of_[k * kNc + work_cells_[k * kNc + t]] = static_cast<int32_t>(wstart[k] + t);
    }
  });
  auto row_at = [&](int a, int32_t j) {
    if (j < 0) return zr;
    const int32_t r = row_of_[static_cast<std::size_t>(a)][static_cast<std::size_t>(j)];
    return r < 0 ? zr : r;
  };
  for_range(nr, 2, threaded, [&](std::size_t k0, std::size_t k1) {
    for (std::size_t k = k0; k < k1; ++k)
      for (uint32_t t = 0; t < work_count_[k]; ++t) {
        const std::size_t w = wstart[k] + t;
        const int32_t i = static_cast<int32_t>(k * kNc + work_cells_[k * kNc + t]);
        const int32_t* up = &work_nbr_[6 * (k * kNc + t)];
        const int32_t* lo = up + 3;
        int32_t* R = &wrow_[12 * w];
        float* C = &wcoef_[10 * w];
        const std::size_t ii = static_cast<std::size_t>(i);
        uint16_t mask = 0;
        auto dir = [&](int s, int a, int32_t j) {  // face (a, j) is Dirichlet: bit s
          if (j >= 0 && kind_[static_cast<std::size_t>(a)][static_cast<std::size_t>(j)] == 1)
            mask = static_cast<uint16_t>(mask | (1u << s));
        };
        for (int a = 0; a < 3; ++a) {
          R[a] = row_at(a, i);
          R[3 + a] = row_at(a, up[a]);
          dir(a, a, i);
          dir(3 + a, a, up[a]);
        }
        C[0] = wc_[ii];
        for (int p = 0; p < 3; ++p) {
          const std::size_t pk = static_cast<std::size_t>(p);
          R[6 + 2 * p] = row_at(kAlpha[p], lo[kBeta[p]]);
          R[7 + 2 * p] = row_at(kBeta[p], lo[kAlpha[p]]);
          dir(6 + 2 * p, kAlpha[p], lo[kBeta[p]]);
          dir(7 + 2 * p, kBeta[p], lo[kAlpha[p]]);
          C[1 + p] = we_[pk][ii];
          C[4 + p] = ca_[pk][ii];
          C[7 + p] = cb_[pk][ii];
        }
        wdmask_[w] = mask;
      }
  });
  auto work_at = [&](long j) { return j < 0 ? zw : work_of_[static_cast<std::size_t>(j)]; };
  for_range(n, 2048, threaded, [&](std::size_t r0, std::size_t r1) {
    for (std::size_t r = r0; r < r1; ++r) {
      const int a = row_axis_[r];
      const std::size_t i = row_loc_[r];
      int32_t* W = &rwork_[4 * r];
      float* C = &rcoef_[4 * r];
      W[0] = work_of_[i];
      W[1] = work_at(row_nbr_[3 * r]);
      int sl = 0;
      for (int bb = 0; bb < 3; ++bb) {
        if (bb == a) continue;
        const std::size_t p = static_cast<std::size_t>(pair_of(a, bb));
        const std::vector<float>& coef = a < bb ? ca_[p] : cb_[p];
        const long up = row_nbr_[3 * r + 1 + static_cast<std::size_t>(sl)];
        W[2 + sl] = work_at(up);
        C[sl] = coef[i];
        C[2 + sl] = up >= 0 ? coef[static_cast<std::size_t>(up)] : 1.0f;
        ++sl;
      }
    }
  });
}

inline void ViscositySystem::dense_strains_range(const double* v, std::size_t w0, std::size_t w1) {
  for (std::size_t w = w0; w < w1; ++w) {
    const int32_t* R = &wrow_[12 * w];
    const float* C = &wcoef_[10 * w];
    double* T = &tw_[6 * w];
    auto V = [&](int j) { return v[static_cast<std::size_t>(R[j])]; };
    // strains(), term for term (V(j) is X at that face: v on unknowns, 0 elsewhere).
    const double wc = C[0];
    for (int a = 0; a < 3; ++a) T[a] = wc * (V(3 + a) - V(a));
    for (int p = 0; p < 3; ++p) {
      const double we = C[1 + p];
      T[3 + p] = we == 0 ? 0.0 : we * (C[4 + p] * (V(kAlpha[p]) - V(6 + 2 * p)) + C[7 + p] * (V(kBeta[p]) - V(7 + 2 * p)));
    }
  }
}

void ViscositySystem::dense_strains(const std::vector<double>& v, bool threaded) {
  for_range(nwork_, 1024, threaded, [&](std::size_t w0, std::size_t w1) { dense_strains_range(v.data(), w0, w1); });
}

void ViscositySystem::dense_dirichlet(const FaceArrays& values, std::vector<double>& y, bool threaded) {
  const std::size_t nc = topo_->num_cells(), nr = rel_blocks_.size(), n = unknowns();
  for (std::size_t a = 0; a < 3; ++a)
    DECANT_CHECK(values[a].size() == nc, "solve_viscosity: expected solid velocities for ", nc, " cells, got ",
                 values[a].size());
  // The strains of g (the solid's velocity on Dirichlet faces, 0 elsewhere): dense_strains'
  // expressions with V(j) = g at the faces of the mask and 0 at the others, which is what
  // strains() reads from X_ in apply_dirichlet.
  for_range(nr, 2, threaded, [&](std::size_t k0, std::size_t k1) {
    for (std::size_t k = k0; k < k1; ++k)
      for (uint32_t t = 0; t < work_count_[k]; ++t) {
        const std::size_t w = wstart_[k] + t;
        double* T = &tw_[6 * w];
        const uint16_t mask = wdmask_[w];
        if (mask == 0) {
          for (int j = 0; j < 6; ++j) T[j] = 0.0;  // wc (0 - 0), we (c (0 - 0) + c (0 - 0)): +0
          continue;
        }
        const int32_t i = static_cast<int32_t>(k * kNc + work_cells_[k * kNc + t]);
        const int32_t* up = &work_nbr_[6 * (k * kNc + t)];
        const int32_t* lo = up + 3;
        const float* C = &wcoef_[10 * w];
        int32_t face[12];
        int axis[12];
        for (int a = 0; a < 3; ++a) {
          face[a] = i, axis[a] = a;
          face[3 + a] = up[a], axis[3 + a] = a;
        }
        for (int p = 0; p < 3; ++p) {
          face[6 + 2 * p] = lo[kBeta[p]], axis[6 + 2 * p] = kAlpha[p];
          face[7 + 2 * p] = lo[kAlpha[p]], axis[7 + 2 * p] = kBeta[p];
        }
        auto V = [&](int j) {
          if (!(mask & (1u << j))) return 0.0;
          const std::size_t f = static_cast<std::size_t>(face[j]);
          return static_cast<double>(values[static_cast<std::size_t>(axis[j])][rel_blocks_[f / kNc] * kNc + f % kNc]);
        };
        const double wc = C[0];
        for (int a = 0; a < 3; ++a) T[a] = wc * (V(3 + a) - V(a));
        for (int p = 0; p < 3; ++p) {
          const double we = C[1 + p];
          T[3 + p] = we == 0 ? 0.0 : we * (C[4 + p] * (V(kAlpha[p]) - V(6 + 2 * p)) + C[7 + p] * (V(kBeta[p]) - V(7 + 2 * p)));
        }
      }
  });
  y.resize(n);
  for_range(n, 2048, threaded, [&](std::size_t r0, std::size_t r1) {
    for (std::size_t r = r0; r < r1; ++r) y[r] = dense_row(r);
  });
}

// gather_row() on the dense stencils, term for term (the zero work cell stands for cells
// without stress, a coefficient 1 for a missing neighbour).
inline double ViscositySystem::dense_row(std::size_t r) const {
  const double* tw = tw_.data();
  const int a = row_axis_[r];
  const int32_t* W = &rwork_[4 * r];
  const float* C = &rcoef_[4 * r];
  double v = tw[6 * static_cast<std::size_t>(W[1]) + static_cast<std::size_t>(a)] -
             tw[6 * static_cast<std::size_t>(W[0]) + static_cast<std::size_t>(a)];
  int sl = 0;
  for (int bb = 0; bb < 3; ++bb) {
    if (bb == a) continue;
    const std::size_t p = static_cast<std::size_t>(pair_of(a, bb));
    v += C[sl] * tw[6 * static_cast<std::size_t>(W[0]) + 3 + p];
    v -= C[2 + sl] * tw[6 * static_cast<std::size_t>(W[2 + sl]) + 3 + p];
    ++sl;
  }
  return v;
}

double ViscositySystem::dense_gather_with_mass_dot(const std::vector<double>& x, std::vector<double>& y, bool threaded) {
  const std::size_t n = unknowns();
  y.resize(n);
  return det_sum(n, threaded, [&](std::size_t r) {
    y[r] = dense_row(r);
    y[r] += mass_[r] * x[r];
    return x[r] * y[r];
  });
}

// A's block diagonal as 7-point stencils: row (a, i) couples to the a-faces at i -+ e_a
// through the normal-stress weights of the cells below and at i (-wc), and to the a-faces
// at i -+ e_b through the shear weights of the edges at i and i + e_b (-coef^2 we): the
// a-a part of K (the a-b part, the cross shear, is what the preconditioner leaves out).
// Its diagonal is A's (diag_).
void ViscositySystem::build_multigrid(bool threaded) {
  const std::size_t n = unknowns();
  StencilMultigrid::Level& L = mg_.fine();
  L.resize(n);
  for_range(n, 2048, threaded, [&](std::size_t r0, std::size_t r1) {
    for (std::size_t r = r0; r < r1; ++r) {
      const int a = row_axis_[r];
      const std::size_t ax = static_cast<std::size_t>(a);
      const std::size_t i = row_loc_[r], k = i / kNc;
      const Int3 lc = local_coord(static_cast<int>(i % kNc));
      const Int3 o = topo_->origin(rel_blocks_[k]);
      L.coord[r] = {o.x + lc.x, o.y + lc.y, o.z + lc.z};
      L.group[r] = static_cast<uint8_t>(a);
      L.diag[r] = diag_[r];
      auto link = [&](int dir, long j, double w) {
        if (j < 0 || w == 0) return;
        const int32_t row = row_of_[ax][static_cast<std::size_t>(j)];
        if (row < 0) return;  // Dirichlet or free face: held at 0
        L.off[6 * r + static_cast<std::size_t>(dir)] = -w;
        L.nbr[6 * r + static_cast<std::size_t>(dir)] = row;
      };
      const long lo = row_nbr_[3 * r];
      const long up = step_slot(slot_nbr_, k, lc, a, 1);
      link(2 * a, lo, lo >= 0 ? wc_[static_cast<std::size_t>(lo)] : 0.0);
      link(2 * a + 1, up, wc_[i]);
      int sl = 1;
      for (int bb = 0; bb < 3; ++bb) {
        if (bb == a) continue;
        const std::size_t p = static_cast<std::size_t>(pair_of(a, bb));
        const std::vector<float>& coef = a < bb ? ca_[p] : cb_[p];
        const long dn = step_slot(slot_nbr_, k, lc, bb, -1);
        const long un = row_nbr_[3 * r + static_cast<std::size_t>(sl++)];
        link(2 * bb, dn, static_cast<double>(coef[i]) * coef[i] * we_[p][i]);
        if (un >= 0) {
          const std::size_t u = static_cast<std::size_t>(un);
          link(2 * bb + 1, un, static_cast<double>(coef[u]) * coef[u] * we_[p][u]);
        }
      }
    }
  });
  mg_.build(threaded);
}

void ViscositySystem::strains(bool threaded) {
  for_range(work_slots_.size(), 2, threaded, [&](std::size_t w0, std::size_t w1) {
    for (std::size_t w = w0; w < w1; ++w) {
      const std::size_t k = work_slots_[w];
      for (uint32_t t = 0; t < work_count_[k]; ++t) {
        const int l = work_cells_[k * kNc + t];
        const std::size_t i = k * kNc + static_cast<std::size_t>(l);
        const int32_t* up = &work_nbr_[6 * (k * kNc + t)];
        const int32_t* lo = up + 3;
        auto X = [&](int a, int32_t j) { return j >= 0 ? X_[static_cast<std::size_t>(a)][static_cast<std::size_t>(j)] : 0.0; };
        const double wc = wc_[i];
        for (int a = 0; a < 3; ++a)
          Tc_[static_cast<std::size_t>(a)][i] = wc * (X(a, up[a]) - X_[static_cast<std::size_t>(a)][i]);
        for (int p = 0; p < 3; ++p) {
          const std::size_t pk = static_cast<std::size_t>(p);
          const int al = kAlpha[p], be = kBeta[p];
          const double we = we_[pk][i];
          Te_[pk][i] = we == 0 ? 0.0
                               : we * (ca_[pk][i] * (X_[static_cast<std::size_t>(al)][i] - X(al, lo[be])) +
                                       cb_[pk][i] * (X_[static_cast<std::size_t>(be)][i] - X(be, lo[al])));
        }
      }
    }
  });
}

// Row r of K x (the strains Tc, Te of x already computed): the divergence of the stresses.
inline double ViscositySystem::gather_row(std::size_t r) const {
  const int a = row_axis_[r];
  const std::size_t i = row_loc_[r];
  const std::vector<double>& tc = Tc_[static_cast<std::size_t>(a)];
  const long lo = row_nbr_[3 * r];
  double v = (lo >= 0 ? tc[static_cast<std::size_t>(lo)] : 0.0) - tc[i];
  int sl = 1;
  for (int bb = 0; bb < 3; ++bb) {
    if (bb == a) continue;
    const std::size_t p = static_cast<std::size_t>(pair_of(a, bb));
    const std::vector<float>& coef = a < bb ? ca_[p] : cb_[p];
    const std::vector<double>& te = Te_[p];
    const long up = row_nbr_[3 * r + static_cast<std::size_t>(sl++)];
    v += coef[i] * te[i];
    if (up >= 0) v -= coef[static_cast<std::size_t>(up)] * te[static_cast<std::size_t>(up)];
  }
  return v;
}

void ViscositySystem::gather(std::vector<double>& y, bool threaded) {
  const std::size_t n = unknowns();
  y.resize(n);
  for_range(n, 2048, threaded, [&](std::size_t r0, std::size_t r1) {
    for (std::size_t r = r0; r < r1; ++r) y[r] = gather_row(r);
  });
}

double ViscositySystem::gather_with_mass_dot(const std::vector<double>& x, std::vector<double>& y, bool threaded) {
  const std::size_t n = unknowns();
  y.resize(n);
  return det_sum(n, threaded, [&](std::size_t r) {
    const double v = gather_row(r);
    y[r] = v;
    y[r] += mass_[r] * x[r];  // as apply(with_mass) adds it: the same rounding
    return x[r] * y[r];
  });
}

void ViscositySystem::ensure_grid() {
  if (grid_ready_) return;
  const std::size_t ncr = rel_blocks_.size() * kNc;
  for (std::size_t a = 0; a < 3; ++a) {
    X_[a].assign(ncr, 0.0);
    Tc_[a].assign(ncr, 0.0);  // zero once: strains() writes only the working cells
    Te_[a].assign(ncr, 0.0);
  }
  grid_ready_ = true;
}

void ViscositySystem::apply(const std::vector<double>& x, std::vector<double>& y, bool with_mass, bool threaded) {
  const std::size_t n = unknowns();
  DECANT_CHECK(x.size() == n, "ViscositySystem::apply: expected ", n, " values, got ", x.size());
  ensure_grid();
  for_range(n, 4096, threaded, [&](std::size_t r0, std::size_t r1) {
    for (std::size_t r = r0; r < r1; ++r) X_[row_axis_[r]][row_loc_[r]] = x[r];
  });
  strains(threaded);
  gather(y, threaded);
  if (with_mass)
    for_range(n, 4096, threaded, [&](std::size_t r0, std::size_t r1) {
      for (std::size_t r = r0; r < r1; ++r) y[r] += mass_[r] * x[r];
    });
}

void ViscositySystem::apply_dirichlet(const FaceArrays& values, std::vector<double>& y, bool threaded) {
  const std::size_t nc = topo_->num_cells(), nr = rel_blocks_.size();
  for (std::size_t a = 0; a < 3; ++a)
    DECANT_CHECK(values[a].size() == nc, "solve_viscosity: expected solid velocities for ", nc, " cells, got ",
                 values[a].size());
  ensure_grid();
  for_range(nr, 2, threaded, [&](std::size_t k0, std::size_t k1) {
    for (std::size_t k = k0; k < k1; ++k)
      for (std::size_t a = 0; a < 3; ++a)
        for (std::size_t l = 0; l < kNc; ++l) {
          const std::size_t i = k * kNc + l;
          X_[a][i] = kind_[a][i] == 1 ? static_cast<double>(values[a][rel_blocks_[k] * kNc + l]) : 0.0;
        }
  });
  strains(threaded);
  gather(y, threaded);
  for (std::size_t a = 0; a < 3; ++a) std::fill(X_[a].begin(), X_[a].end(), 0.0);
}

ViscosityResult solve_viscosity(const SparseTopology& topo, const ViscosityParams& prm, std::span<const float> phi,
                                const FaceArrays& fraction, const FaceArrays& u_solid, FaceArrays& u,
                                const ViscosityOptions& opt, ViscositySystem& S, bool threaded) {
  ViscosityResult res;
  if (prm.viscosity_cell.empty() && prm.viscosity == 0) {
    res.skipped = true;
    return res;
  }
  const std::size_t nc = topo.num_cells();
  DECANT_CHECK(u[0].size() == nc && u[1].size() == nc && u[2].size() == nc, "solve_viscosity: expected velocities for ",
               nc, " cells, got ", u[0].size());
  S.build(topo, prm, phi, fraction, opt, threaded);
  const std::size_t n = S.unknowns();
  res.unknowns = n;
  if (n == 0) {
    S.prev_dt_ = 0;  // nothing to warm the next solve with
    return res;
  }
  // b = M u* - K g (g: the solid's velocity on Dirichlet faces); x0 = u*, plus the last
  // solve's viscous change where it has one (warm start).
  const bool dense = opt.dense_product;
  if (dense)
    S.dense_dirichlet(u_solid, S.q_, threaded);
  else
    S.apply_dirichlet(u_solid, S.q_, threaded);
  S.b_.resize(n);
  S.x_.resize(n + 1);
  S.x_[n] = 0.0;  // the dense product's "not an unknown"
  const std::size_t nr = S.rel_blocks_.size();
  auto block_key = [&](std::size_t global_block) {  // the same block in the last solve's topology
    const Int3 o = topo.origin(global_block);
    return pack_block({block_of(o.x), block_of(o.y), block_of(o.z)});
  };
  std::vector<int32_t> prev_slot;
  const bool warm = opt.warm_start && S.prev_dt_ > 0 && !S.prev_slot_of_.empty();
  if (warm) {
    prev_slot.assign(nr, -1);
    for (std::size_t k = 0; k < nr; ++k) {
      const uint64_t key = block_key(S.rel_blocks_[k]);
      const auto it = std::lower_bound(S.prev_slot_of_.begin(), S.prev_slot_of_.end(), std::make_pair(key, int32_t{-1}));
      if (it != S.prev_slot_of_.end() && it->first == key) prev_slot[k] = it->second;
    }
  }
  const double warm_scale = warm ? prm.dt / S.prev_dt_ : 0.0;
  for_range(n, 4096, threaded, [&](std::size_t r0, std::size_t r1) {
    for (std::size_t r = r0; r < r1; ++r) {
      const double us = u[S.row_axis_[r]][S.row_cell_[r]];
      S.x_[r] = us;
      S.b_[r] = S.mass_[r] * us - S.q_[r];
    }
  });
  if (warm) {
    // Rows of a slot and the last solve's rows of its block are both in (voxel, axis)
    // order: one merge per slot finds each face's last change (0 where the face was not an
    // unknown then, as the per-face array this replaces held; cup pour: its fill of every
    // face of the relevant blocks and the scatter were ~0.13 ms per solve).
    for_range(nr, 2, threaded, [&](std::size_t k0, std::size_t k1) {
      for (std::size_t k = k0; k < k1; ++k) {
        const int32_t ps = prev_slot[k];
        if (ps < 0) continue;
        std::size_t q = S.prev_start_[static_cast<std::size_t>(ps)];
        const std::size_t qe = S.prev_start_[static_cast<std::size_t>(ps) + 1];
        for (std::size_t r = S.row_start_[k]; r < S.row_start_[k + 1]; ++r) {
          const uint32_t key = (S.row_loc_[r] % kNc) * 3 + S.row_axis_[r];
          while (q < qe && S.prev_key_[q] < key) ++q;
          const float d = q < qe && S.prev_key_[q] == key ? S.prev_delta_[q] : 0.0f;
          S.x_[r] += warm_scale * d;
        }
      }
    });
  }
  if (dense) {  // q = A x0: apply(with_mass) on the dense stencils (bitwise the same)
    S.dense_strains(S.x_, threaded);
    S.dense_gather_with_mass_dot(S.x_, S.q_, threaded);
  } else {
    S.x_.resize(n);  // apply() takes exactly the unknowns
    S.apply(S.x_, S.q_, true, threaded);
  }
  S.r_.resize(n);
  S.z_.resize(n);
  S.p_.assign(n + 1, 0.0);  // p_[n] == 0: the dense product's "not an unknown"
  if (!dense) S.ensure_grid();
  res.stiffness = S.stiffness_;
  const bool mg = opt.preconditioner == ViscosityPreconditioner::kMultigrid ||
                  (opt.preconditioner == ViscosityPreconditioner::kAuto && S.stiffness_ >= opt.auto_stiffness);
  for_range(n, 4096, threaded, [&](std::size_t r0, std::size_t r1) {
    for (std::size_t r = r0; r < r1; ++r) S.r_[r] = S.b_[r] - S.q_[r];
  });
  const double bnorm = std::sqrt(det_sum(n, threaded, [&](std::size_t i) { return S.b_[i] * S.b_[i]; }));
  double rnorm = std::sqrt(det_sum(n, threaded, [&](std::size_t i) { return S.r_[i] * S.r_[i]; }));
  int it = 0;
  if (bnorm > 0 && rnorm > opt.tolerance * bnorm) {
    if (mg) {
      S.build_multigrid(threaded);
      res.levels = S.mg_.levels();
    }
    // Each pass over the unknowns does all it can (the matrix product's mass term and
    // p.Ap; the updates of x and r and |r|^2; the Jacobi step and r.z; the new direction
    // and its scatter into the strain grid): four parallel loops per iteration instead of
    // ten, on a system of ~30k unknowns (cup pour) where each loop is a few microseconds
    // of work. Every value and every sum is what the separate loops computed (det_sum's
    // chunks and order): bitwise the same.
    auto precondition_dot = [&] {
      if (mg) {
        S.mg_.vcycle(S.r_, S.z_, threaded);
        return det_sum(n, threaded, [&](std::size_t i) { return S.r_[i] * S.z_[i]; });
      }
      return det_sum(n, threaded, [&](std::size_t i) {
        S.z_[i] = S.r_[i] / S.diag_[i];
        return S.r_[i] * S.z_[i];
      });
    };
    if (dense && !mg) {
      // Jacobi on the dense stencils: the whole PCG as one run_phases region
      // (kernels/parallel_phases.h), four phases per iteration (strains of p; K p + M p
      // and p.Ap; x, r, |r|^2, z and r.z in one pass; the new p) instead of five parallel
      // loops, each with its fork/join and det_sum's allocation. The same values in the same
      // order: each sum is det_sum's (fixed 4096-term chunks, chunk sums in chunk order),
      // so the result is bitwise the loop version below (test DenseProductIsBitwiseTheGridProduct).
      const std::size_t nch = (n + kDetSumChunk - 1) / kDetSumChunk;
      std::vector<double> part_rr(nch), part_rz(nch);
      // x += alpha p, r -= alpha q (alpha != 0), then z = r / diag: |r|^2 and r.z over
      // det_sum's chunks.
      auto update = [&](PhaseTeam& team, double alpha, bool move) {
        team.run(nch, [&](std::size_t c) {
          double srr = 0, srz = 0;
          const std::size_t e = (c + 1) * kDetSumChunk < n ? (c + 1) * kDetSumChunk : n;
          for (std::size_t i = c * kDetSumChunk; i < e; ++i) {
            if (move) {
              S.x_[i] += alpha * S.p_[i];
              S.r_[i] -= alpha * S.q_[i];
            }
            srr += S.r_[i] * S.r_[i];
            S.z_[i] = S.r_[i] / S.diag_[i];
            srz += S.r_[i] * S.z_[i];
          }
          part_rr[c] = srr;
          part_rz[c] = srz;
        });
        double rr = 0, rz = 0;
        for (std::size_t c = 0; c < nch; ++c) {
          rr += part_rr[c];
          rz += part_rz[c];
        }
        return std::make_pair(rr, rz);
      };
      run_phases(threaded, [&](PhaseTeam& team) {
        double rz = update(team, 0.0, false).second;
        team.for_chunks(n, 4096, [&](std::size_t r0, std::size_t r1) {
          for (std::size_t r = r0; r < r1; ++r) S.p_[r] = S.z_[r];
        });
        while (it < opt.max_iterations) {
          team.for_chunks(S.nwork_, 1024, [&](std::size_t w0, std::size_t w1) { S.dense_strains_range(S.p_.data(), w0, w1); });
          const double pAp = team.sum(n, [&](std::size_t r) {
            S.q_[r] = S.dense_row(r);
            S.q_[r] += S.mass_[r] * S.p_[r];
            return S.p_[r] * S.q_[r];
          });
          if (!(pAp > 0)) break;
          const double alpha = rz / pAp;
          ++it;
          const auto [rr, rz_new] = update(team, alpha, true);
          rnorm = std::sqrt(rr);
          if (rnorm <= opt.tolerance * bnorm) break;
          const double beta = rz_new / rz;
          rz = rz_new;
          team.for_chunks(n, 4096, [&](std::size_t r0, std::size_t r1) {
            for (std::size_t r = r0; r < r1; ++r) S.p_[r] = S.z_[r] + beta * S.p_[r];
          });
        }
      });
    } else {
    double rz = precondition_dot();
    for_range(n, 4096, threaded, [&](std::size_t r0, std::size_t r1) {
      for (std::size_t r = r0; r < r1; ++r) {
        S.p_[r] = S.z_[r];
        if (!dense) S.X_[S.row_axis_[r]][S.row_loc_[r]] = S.p_[r];
      }
    });
    while (it < opt.max_iterations) {
      double pAp;
      if (dense) {
        S.dense_strains(S.p_, threaded);
        pAp = S.dense_gather_with_mass_dot(S.p_, S.q_, threaded);
      } else {
        S.strains(threaded);  // of p, scattered into X_ above
        pAp = S.gather_with_mass_dot(S.p_, S.q_, threaded);
      }
      if (!(pAp > 0)) break;
      const double alpha = rz / pAp;
      ++it;
      rnorm = std::sqrt(det_sum(n, threaded, [&](std::size_t i) {
        S.x_[i] += alpha * S.p_[i];
        S.r_[i] -= alpha * S.q_[i];
        return S.r_[i] * S.r_[i];
      }));
      if (rnorm <= opt.tolerance * bnorm) break;
      const double rz_new = precondition_dot();
      const double beta = rz_new / rz;
      rz = rz_new;
      for_range(n, 4096, threaded, [&](std::size_t r0, std::size_t r1) {
        for (std::size_t r = r0; r < r1; ++r) {
          S.p_[r] = S.z_[r] + beta * S.p_[r];
          if (!dense) S.X_[S.row_axis_[r]][S.row_loc_[r]] = S.p_[r];
        }
      });
    }
    }
  }
  res.iterations = it;
  res.residual = bnorm > 0 ? rnorm / bnorm : 0.0;
  if (opt.warm_start) {  // this solve's viscous change, for the next one
    S.prev_delta_.resize(n);
    S.prev_key_.resize(n);
    for_range(n, 4096, threaded, [&](std::size_t r0, std::size_t r1) {
      for (std::size_t r = r0; r < r1; ++r) {
        S.prev_delta_[r] = static_cast<float>(S.x_[r] - static_cast<double>(u[S.row_axis_[r]][S.row_cell_[r]]));
        S.prev_key_[r] = static_cast<uint16_t>((S.row_loc_[r] % kNc) * 3 + S.row_axis_[r]);
      }
    });
    S.prev_start_ = S.row_start_;
    S.prev_slot_of_.resize(nr);
    for (std::size_t k = 0; k < nr; ++k) S.prev_slot_of_[k] = {block_key(S.rel_blocks_[k]), static_cast<int32_t>(k)};
    std::sort(S.prev_slot_of_.begin(), S.prev_slot_of_.end());
    S.prev_dt_ = prm.dt;
  }
  for_range(n, 4096, threaded, [&](std::size_t r0, std::size_t r1) {
    for (std::size_t r = r0; r < r1; ++r) u[S.row_axis_[r]][S.row_cell_[r]] = static_cast<float>(S.x_[r]);
  });
  return res;
}

void cell_viscosity_from_particles(const SparseTopology& topo, const ParticleBins& bins,
                                   std::span<const float> mu_particle, float mu_default, std::vector<float>& mu_cell,
                                   bool threaded) {
  const std::size_t nb = topo.num_blocks(), nc = topo.num_cells();
  DECANT_CHECK(bins.cell_start.size() == nc + 1, "cell_viscosity_from_particles: bins hold ", bins.cell_start.size(),
               " offsets, expected ", nc + 1, " (bin_particles on this topology)");
  DECANT_CHECK(mu_particle.size() == bins.order.size(), "cell_viscosity_from_particles: expected ", bins.order.size(),
               " particle viscosities, got ", mu_particle.size());
  mu_cell.resize(nc);
  for_range(nb, 2, threaded, [&](std::size_t b0, std::size_t b1) {
    for (std::size_t b = b0; b < b1; ++b)
      for (int l = 0; l < kBlockVoxels; ++l) {
        const Int3 lc = local_coord(l);
        double sum = 0;
        std::size_t n = 0;
        for (int d = 0; d < 27; ++d) {
          const long c = offset_cell(topo, b, lc, d / 9 - 1, (d / 3) % 3 - 1, d % 3 - 1);
          if (c < 0) continue;
          for (uint32_t s = bins.cell_start[static_cast<std::size_t>(c)]; s < bins.cell_start[static_cast<std::size_t>(c) + 1]; ++s)
            sum += mu_particle[bins.order[s]];
          n += bins.cell_start[static_cast<std::size_t>(c) + 1] - bins.cell_start[static_cast<std::size_t>(c)];
        }
        mu_cell[b * kNc + static_cast<std::size_t>(l)] = n > 0 ? static_cast<float>(sum / static_cast<double>(n)) : mu_default;
      }
  });
}

}  // namespace decant::kernels
