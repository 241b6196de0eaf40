#include "kernels/pressure.h"

#include "kernels/parallel_phases.h"
#include "kernels/parallel_range.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>

#include "kernels/det_sum.h"
#include "kernels/error.h"

namespace decant::kernels {



std::size_t PressureWorkspace::memory_bytes() const {
  return (diag.capacity() + rhs.capacity() + x.capacity() + r.capacity() + z.capacity() + p.capacity() +
          Ap.capacity() + row_cell.capacity() + liquid.capacity()) * 8 +
         (word_row.capacity() + block_row.capacity()) * 4 + multigrid.memory_bytes();
}

namespace {

long neighbour_cell(const SparseTopology& topo, std::size_t b, Int3 c, int axis, int sign) {
  int p[3] = {c.x, c.y, c.z};
  int d[3] = {0, 0, 0};
  p[axis] += sign;
  if (p[axis] < 0) d[axis] = -1;
  if (p[axis] >= kBlockDim) d[axis] = 1;
  const int nb = topo.neighbour(b, d[0], d[1], d[2]);
  if (nb < 0) return -1;
  return static_cast<long>(nb) * kBlockVoxels + local_index(p[0], p[1], p[2]);
}

// The six face-neighbour blocks of block b (-x, +x, -y, +y, -z, +z; -1: none), looked up
// once per block.
struct Sides {
  int s[6];
  Sides(const SparseTopology& topo, std::size_t b) {
    for (int axis = 0; axis < 3; ++axis)
      for (int k = 0; k < 2; ++k) {
        int d[3] = {0, 0, 0};
        d[axis] = k ? 1 : -1;
        s[2 * axis + k] = topo.neighbour(b, d[0], d[1], d[2]);
      }
  }
  // The cell next to cell (block b, local l, local coordinate c) along axis, sgn = -1 or
  // +1; -1 if its block is not allocated. As neighbour_cell().
  long next(std::size_t b, int l, const int (&c)[3], int axis, int sgn) const {
    constexpr int stride[3] = {64, 8, 1};
    const long id = static_cast<long>(b) * kBlockVoxels + l;
    if (sgn < 0) {
      if (c[axis] > 0) return id - stride[axis];
      const int nb = s[2 * axis];
      return nb < 0 ? -1 : static_cast<long>(nb) * kBlockVoxels + l + 7 * stride[axis];
    }
    if (c[axis] < kBlockDim - 1) return id + stride[axis];
    const int nb = s[2 * axis + 1];
    return nb < 0 ? -1 : static_cast<long>(nb) * kBlockVoxels + l - 7 * stride[axis];
  }
};

double ghost(double q_liquid, double phi_liquid, double phi_air, double theta_min) {
  const double theta = std::max(phi_liquid / (phi_liquid - phi_air), theta_min);
  return q_liquid * (theta - 1.0) / theta;
}

}  // namespace

PressureResult project(const SparseTopology& topo, const std::vector<float>& phi,
                       const FaceArrays& fraction, const FaceArrays& u_solid, FaceArrays& u,
                       std::vector<float>& pressure, FaceFlags& valid,
                       const PressureOptions& opt, PressureWorkspace& ws, bool threaded) {
  const std::size_t nb = topo.num_blocks(), nc = topo.num_cells();
  DECANT_CHECK(phi.size() == nc && u[0].size() == nc && fraction[0].size() == nc,
               "project: expected arrays of ", nc, " cells, got phi ", phi.size(), ", u ", u[0].size(),
               ", fraction ", fraction[0].size());
  // Rows: liquid cells, numbered in block order then voxel order. Pass 1, per block: the
  // liquid cells' bit mask (8 words, as the topology's active words) and their count; also
  // the outputs' defaults (q = 0, no valid face). Then the rows by prefix sums, and pass 2
  // numbers and assembles the liquid cells alone, a neighbour's row from the masks (rank of
  // its bit) instead of a cell -> row array over every cell of every block (filling that,
  // and the multigrid level before the assembly overwrote it, was most of the 0.8 ms of
  // numbering and assembly at 2 threads, dam break 105k particles, 16.7k rows in 152 blocks).
  PressureWorkspace& A = ws;
  ws.liquid.resize(8 * nb);
  ws.word_row.resize(8 * nb);
  ws.block_row.resize(nb + 1);
  pressure.resize(nc);
  for (std::size_t a = 0; a < 3; ++a) valid[a].resize(nc);
  for_range(nb, 4, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t k = a; k < b; ++k) {
      const std::size_t c0 = k * kBlockVoxels;
      std::fill_n(pressure.data() + c0, kBlockVoxels, 0.0f);
      for (std::size_t ax = 0; ax < 3; ++ax) std::fill_n(valid[ax].data() + c0, kBlockVoxels, uint8_t{0});
      uint32_t count = 0;
      for (int w = 0; w < 8; ++w) {
        const float* f = phi.data() + c0 + 64 * static_cast<std::size_t>(w);
        uint64_t word = 0;
        for (int j = 0; j < 64; ++j) word |= static_cast<uint64_t>(f[j] < 0) << j;
        ws.liquid[8 * k + static_cast<std::size_t>(w)] = word;
        count += static_cast<uint32_t>(std::popcount(word));
      }
      ws.block_row[k + 1] = count;
    }
  });
  ws.block_row[0] = 0;
  for (std::size_t k = 0; k < nb; ++k) {
    int32_t r = static_cast<int32_t>(ws.block_row[k]);
    for (std::size_t w = 8 * k; w < 8 * k + 8; ++w) {
      ws.word_row[w] = r;
      r += std::popcount(ws.liquid[w]);
    }
    ws.block_row[k + 1] = static_cast<uint32_t>(r);
  }
  const std::size_t n = ws.block_row[nb];
  A.n = n;
  A.diag.resize(n);
  ws.rhs.resize(n);
  ws.row_cell.resize(n);
  std::vector<double>& rhs = ws.rhs;
  std::vector<int64_t>& row_cell = ws.row_cell;
  const bool use_mg = opt.preconditioner == Preconditioner::kMultigrid && n > 0;
  // The float matrix (the multigrid's fine level) holds the couplings for CG's product too.
  StencilMultigrid::Level& M = ws.multigrid.fine();
  M.resize_unfilled(n);
  // Pass 2: numbering and assembly, block by block (rows of a block are consecutive).
  for_range(nb, 1, threaded, [&](std::size_t ba, std::size_t bb) {
    for (std::size_t blk = ba; blk < bb; ++blk) {
      std::size_t r = ws.block_row[blk];
      if (r == ws.block_row[blk + 1]) continue;
      const Sides sides(topo, blk);
      const Int3 o = topo.origin(blk);
      for (int wd = 0; wd < 8; ++wd)
        for (uint64_t bits = ws.liquid[8 * blk + static_cast<std::size_t>(wd)]; bits; bits &= bits - 1, ++r) {
          const int l = wd * 64 + std::countr_zero(bits);
          const std::size_t id = blk * kBlockVoxels + static_cast<std::size_t>(l);
          const Int3 c = local_coord(l);
          const int cc[3] = {c.x, c.y, c.z};
          row_cell[r] = static_cast<int64_t>(id);
          M.coord[r] = {o.x + c.x, o.y + c.y, o.z + c.z};
          M.group[r] = 0;
          float* off = &M.off[6 * r];
          int32_t* nbr = &M.nbr[6 * r];
          double diag = 0, b = 0;
          for (int axis = 0; axis < 3; ++axis)
            for (int sgn = -1; sgn <= 1; sgn += 2) {
              const long nbc = sides.next(blk, l, cc, axis, sgn);
              const long face = sgn < 0 ? static_cast<long>(id) : nbc;
              const int d = 2 * axis + (sgn > 0 ? 1 : 0);
              off[d] = 0.0f;
              nbr[d] = -1;
              if (face < 0) continue;  // unallocated neighbour: treated as a closed face
              const std::size_t f = static_cast<std::size_t>(face);
              const double w = fraction[static_cast<std::size_t>(axis)][f];
              b -= sgn * (w * u[static_cast<std::size_t>(axis)][f] + (1.0 - w) * u_solid[static_cast<std::size_t>(axis)][f]);
              if (w <= 0) continue;
              const int32_t rn = ws.row_of(static_cast<std::size_t>(nbc));
              if (rn >= 0) {
                diag += w;
                off[d] = static_cast<float>(-w);  // exact: w is a float
                nbr[d] = rn;
              } else {
                const double theta = std::max(phi[id] / (phi[id] - static_cast<double>(phi[static_cast<std::size_t>(nbc)])), opt.theta_min);
                diag += w / theta;
              }
            }
          if (diag <= 0) {  // enclosed in solid: decoupled, q = 0
            diag = 1;
            b = 0;
          }
          A.diag[r] = diag;
          rhs[r] = b;
          M.diag[r] = static_cast<float>(diag);
        }
    }
  });
  PressureResult res;
  res.unknowns = n;
  // Hierarchy.
  res.levels = 1;
  if (use_mg) {
    StencilMultigrid::Options mo;
    mo.max_levels = 16;
    mo.coarse_scale = opt.coarse_scale;
    ws.multigrid.set_options(mo);
    ws.multigrid.build(threaded);
    res.levels = ws.multigrid.levels();
  }
  const StencilMultigrid::Level& F = ws.multigrid.fine();  // build() may have moved the levels
  // x = 0 and r = rhs are written by the first pass of the solve (|b|'s), in parallel: as
  // x.assign(n, 0) and r = rhs before the region they were two serial passes over n doubles
  // (dam break at 1e5 particles, first 20 steps: 0.18 ms per call at 1 thread, 0.25-0.37 ms
  // at 2, where r's copy read rhs from the other core's cache).
  ws.x.resize(n);
  ws.r.resize(n);
  ws.z.resize(n);
  ws.p.resize(n);
  ws.Ap.resize(n);
  std::vector<double>&x = ws.x, &r = ws.r, &z = ws.z, &p = ws.p, &Ap = ws.Ap;
  // CG with each vector update fused into the pass of the dot product that follows it
  // (det_sum calls f(i) once per i, in its fixed chunks, so the writes inside f are the
  // loop and the sums are those of separate passes: bitwise as before). Per iteration 5
  // parallel passes besides the V-cycle instead of 9 (at ~13k rows each pass is tens of
  // microseconds, and its fork/join was a large part of it on 2 threads).
  float* mg_in = use_mg ? ws.multigrid.fine().b.data() : nullptr;  // the V-cycle's input, float(r)
  // The whole solve is one run_phases region (kernels/parallel_phases.h): each pass below
  // and each pass of the V-cycle is a phase of the same team, ~17 per iteration, instead
  // of a tbb::parallel_for each. The sums are the team's fixed-chunk sums, bitwise det_sum's.
  run_phases(threaded, [&](PhaseTeam& team) {
    const double bnorm = std::sqrt(team.sum(n, [&](std::size_t i) {
      x[i] = 0.0;
      r[i] = rhs[i];
      if (mg_in) mg_in[i] = static_cast<float>(rhs[i]);
      return rhs[i] * rhs[i];
    }));
    // z = M^-1 r (the V-cycle reads mg_in, written by the pass before) and r.z; also
    // p = z when `first`.
    auto precondition_dot = [&](bool first) {
      if (!use_mg) return team.sum(n, [&](std::size_t i) {
          z[i] = r[i] / A.diag[i];
          if (first) p[i] = z[i];
          return r[i] * z[i];
        });
      ws.multigrid.vcycle_fine(team);
      const std::vector<float>& mg_out = ws.multigrid.fine().x;
      return team.sum(n, [&](std::size_t i) {
        z[i] = mg_out[i];
        if (first) p[i] = z[i];
        return r[i] * z[i];
      });
    };
    if (!(bnorm > 0)) return;
    double rz = precondition_dot(true);
    double rnorm = bnorm;
    int it = 0;
    while (it < opt.max_iterations) {
      // Ap = A p in its own pass (chunks of 1024 rows balance 2 threads), then p.Ap in
      // det_sum's fixed 4096-row chunks.
      team.for_chunks(n, 1024, [&](std::size_t a, std::size_t b) {
        for (std::size_t i = a; i < b; ++i) {
          double s = A.diag[i] * p[i];
          for (int d = 0; d < 6; ++d) {
            const int32_t j = F.nbr[6 * i + static_cast<std::size_t>(d)];
            if (j >= 0) s += static_cast<double>(F.off[6 * i + static_cast<std::size_t>(d)]) * p[static_cast<std::size_t>(j)];
          }
          Ap[i] = s;
        }
      });
      const double pAp = team.sum(n, [&](std::size_t i) { return p[i] * Ap[i]; });
      if (!(pAp > 0)) break;
      const double alpha = rz / pAp;
      // x += alpha p, r -= alpha Ap, the V-cycle's input and r.r in one pass.
      const double rr = team.sum(n, [&](std::size_t i) {
        x[i] += alpha * p[i];
        r[i] -= alpha * Ap[i];
        if (mg_in) mg_in[i] = static_cast<float>(r[i]);
        return r[i] * r[i];
      });
      ++it;
      rnorm = std::sqrt(rr);
      if (rnorm <= opt.tolerance * bnorm) break;
      const double rz_new = precondition_dot(false);
      const double beta = rz_new / rz;
      rz = rz_new;
      team.for_chunks(n, 2048, [&](std::size_t a, std::size_t b) {
        for (std::size_t i = a; i < b; ++i) p[i] = z[i] + beta * p[i];
      });
    }
    res.iterations = it;
    res.residual = rnorm / bnorm;
  });
  // Pressure per cell and the gradient update on the faces, row by row: a face is updated
  // when it is open (w > 0) and one of its two cells is liquid. Row r (cell c) updates the
  // three faces of c (its lower faces, c liquid) and, on each axis, the face of its upper
  // neighbour when that neighbour is not liquid (only c can update that face); every
  // updated face is written by one row. The same faces and values as visiting every cell
  // of every block (test Pressure.UpdatesExactlyTheOpenFacesBesideTheLiquid); that visit
  // was 13% of the pressure node's CPU (perf, dam break 105k particles, 1 thread). Block by
  // block, neighbours through the liquid masks as in the assembly.
  for_range(nb, 1, threaded, [&](std::size_t ba, std::size_t bb) {
    for (std::size_t blk = ba; blk < bb; ++blk) {
      std::size_t i = ws.block_row[blk];
      if (i == ws.block_row[blk + 1]) continue;
      const Sides sides(topo, blk);
      for (int wd = 0; wd < 8; ++wd)
        for (uint64_t bits = ws.liquid[8 * blk + static_cast<std::size_t>(wd)]; bits; bits &= bits - 1, ++i) {
          const int l = wd * 64 + std::countr_zero(bits);
          const std::size_t id = blk * kBlockVoxels + static_cast<std::size_t>(l);
          const Int3 c = local_coord(l);
          const int cc[3] = {c.x, c.y, c.z};
          pressure[id] = static_cast<float>(x[i]);
          for (int axis = 0; axis < 3; ++axis) {
            const std::size_t ax = static_cast<std::size_t>(axis);
            // The face of this cell (between lo and id): id is liquid.
            const long lo = sides.next(blk, l, cc, axis, -1);
            if (lo >= 0) {
              const float w = fraction[ax][id];
              if (w > 0) {
                const int32_t rl = ws.row_of(static_cast<std::size_t>(lo));
                const double qu = x[i];
                const double ql = rl >= 0 ? x[static_cast<std::size_t>(rl)]
                                          : ghost(x[i], phi[id], phi[static_cast<std::size_t>(lo)], opt.theta_min);
                u[ax][id] = static_cast<float>(u[ax][id] - (qu - ql));
                valid[ax][id] = w >= opt.min_valid_fraction ? 1 : 0;
              }
            }
            // The face of the upper neighbour hi (between id and hi), when hi is not liquid.
            const long hi = sides.next(blk, l, cc, axis, 1);
            if (hi >= 0 && ws.row_of(static_cast<std::size_t>(hi)) < 0) {
              const std::size_t f = static_cast<std::size_t>(hi);
              const float w = fraction[ax][f];
              if (w > 0) {
                const double qu = ghost(x[i], phi[id], phi[f], opt.theta_min);
                const double ql = x[i];
                u[ax][f] = static_cast<float>(u[ax][f] - (qu - ql));
                valid[ax][f] = w >= opt.min_valid_fraction ? 1 : 0;
              }
            }
          }
        }
    }
  });
  return res;
}

void extrapolate_velocity(const SparseTopology& topo, FaceArrays& u, FaceFlags& valid, int layers,
                          bool threaded) {
  // Only active voxels are visited: every face a kernel reads (a particle's stencil, its
  // RK2 midpoint's, the faces of liquid cells) lies within two voxels of a particle's cell,
  // well inside the dilation, and inactive voxels are never valid, so skipping them
  // changes no value that is read. Neighbours across the block's faces come from the six
  // face-neighbour blocks, looked up once per block.
  //
  // The flags of each layer are also kept as bit masks (8 words of 64 per block and
  // component, bit l = local index l), so that a layer visits only its frontier: the
  // active invalid faces with a valid face neighbour, found by shifting the masks (one
  // word is an x slab, bit = y * 8 + z). The values are those of visiting every active
  // voxel (the same sums in the same order, read against the previous layer's flags);
  // visiting every voxel was 6.7% of the dam break's CPU (perf, 105k particles, 5 layers).
  const std::size_t nb = topo.num_blocks();
  const std::size_t nw = nb * 8;
  std::array<std::vector<uint64_t>, 3> mask, next;
  for (std::size_t ax = 0; ax < 3; ++ax) {
    DECANT_CHECK(valid[ax].size() == nb * kBlockVoxels && u[ax].size() == nb * kBlockVoxels,
                 "extrapolate_velocity: expected ", nb * kBlockVoxels, " faces, got ", u[ax].size(), " velocities and ",
                 valid[ax].size(), " flags");
    mask[ax].assign(nw, 0);
  }
  for_range(nw, 256, threaded, [&](std::size_t w0, std::size_t w1) {
    for (std::size_t ax = 0; ax < 3; ++ax)
      for (std::size_t w = w0; w < w1; ++w) {
        uint64_t word = 0;
        const uint8_t* f = &valid[ax][w * 64];
        for (int j = 0; j < 64; ++j) word |= static_cast<uint64_t>(f[j] != 0) << j;
        mask[ax][w] = word;
      }
  });
  constexpr uint64_t kZ0 = 0x0101010101010101ull, kZ7 = 0x8080808080808080ull;
  for (std::size_t ax = 0; ax < 3; ++ax) next[ax].resize(nw);
  for (int layer = 0; layer < layers; ++layer) {
    // next starts as mask, block by block inside the parallel pass (a block sets bits
    // only in its own 8 words; the serial copy `next = mask` ran on one core each layer).
    for_range(nb, 4, threaded, [&](std::size_t a, std::size_t b) {
      for (std::size_t ax = 0; ax < 3; ++ax)
        std::copy(mask[ax].begin() + static_cast<std::ptrdiff_t>(a * 8), mask[ax].begin() + static_cast<std::ptrdiff_t>(b * 8),
                  next[ax].begin() + static_cast<std::ptrdiff_t>(a * 8));
      for (std::size_t k = a; k < b; ++k) {
        int side[3][2];
        for (int axis = 0; axis < 3; ++axis)
          for (int s = 0; s < 2; ++s) {
            int d[3] = {0, 0, 0};
            d[axis] = s ? 1 : -1;
            side[axis][s] = topo.neighbour(k, d[0], d[1], d[2]);
          }
        for (std::size_t ax = 0; ax < 3; ++ax) {
          const uint64_t* m = &mask[ax][k * 8];
          auto words = [&](int s) -> const uint64_t* { return s < 0 ? nullptr : &mask[ax][static_cast<std::size_t>(s) * 8]; };
          const uint64_t *xm = words(side[0][0]), *xp = words(side[0][1]), *ym = words(side[1][0]),
                         *yp = words(side[1][1]), *zm = words(side[2][0]), *zp = words(side[2][1]);
          for (int wd = 0; wd < 8; ++wd) {
            uint64_t near = (m[wd] << 1 & ~kZ0) | (m[wd] >> 1 & ~kZ7) | (m[wd] << 8) | (m[wd] >> 8);
            if (zm) near |= zm[wd] >> 7 & kZ0;
            if (zp) near |= zp[wd] << 7 & kZ7;
            if (ym) near |= ym[wd] >> 56;
            if (yp) near |= yp[wd] << 56;
            near |= wd > 0 ? m[wd - 1] : (xm ? xm[7] : 0);
            near |= wd < 7 ? m[wd + 1] : (xp ? xp[0] : 0);
            uint64_t cand = near & topo.active_word(k, wd) & ~m[wd];
            while (cand) {
              const int l = wd * 64 + std::countr_zero(cand);
              cand &= cand - 1;
              const std::size_t id = k * kBlockVoxels + static_cast<std::size_t>(l);
              const Int3 c = local_coord(l);
              const int cc[3] = {c.x, c.y, c.z};
              constexpr long stride[3] = {64, 8, 1};
              long nbr[6];
              for (int axis = 0; axis < 3; ++axis) {
                const long i = static_cast<long>(id);
                if (cc[axis] > 0) {
                  nbr[2 * axis] = i - stride[axis];
                } else {
                  const int s = side[axis][0];
                  nbr[2 * axis] = s < 0 ? -1 : static_cast<long>(s) * kBlockVoxels + l + 7 * stride[axis];
                }
                if (cc[axis] < kBlockDim - 1) {
                  nbr[2 * axis + 1] = i + stride[axis];
                } else {
                  const int s = side[axis][1];
                  nbr[2 * axis + 1] = s < 0 ? -1 : static_cast<long>(s) * kBlockVoxels + l - 7 * stride[axis];
                }
              }
              double sum = 0;
              int cnt = 0;
              for (int d = 0; d < 6; ++d) {
                const long j = nbr[d];
                if (j >= 0 && (mask[ax][static_cast<std::size_t>(j) >> 6] >> (j & 63) & 1u)) {
                  sum += u[ax][static_cast<std::size_t>(j)];
                  ++cnt;
                }
              }
              if (cnt > 0) {
                u[ax][id] = static_cast<float>(sum / cnt);
                valid[ax][id] = 1;
                next[ax][id >> 6] |= uint64_t{1} << (id & 63);
              }
            }
          }
        }
      }
    });
    std::swap(mask, next);
  }
}

std::vector<double> liquid_divergence(const SparseTopology& topo, const std::vector<float>& phi,
                                      const FaceArrays& fraction, const FaceArrays& u_solid,
                                      const FaceArrays& u) {
  std::vector<double> out;
  for (std::size_t k = 0; k < topo.num_blocks(); ++k)
    for (int l = 0; l < kBlockVoxels; ++l) {
      const std::size_t id = k * kBlockVoxels + static_cast<std::size_t>(l);
      if (!(phi[id] < 0)) continue;
      const Int3 c = local_coord(l);
      double s = 0;
      for (int axis = 0; axis < 3; ++axis)
        for (int sgn = -1; sgn <= 1; sgn += 2) {
          const long face = sgn < 0 ? static_cast<long>(id) : neighbour_cell(topo, k, c, axis, sgn);
          if (face < 0) continue;
          const std::size_t f = static_cast<std::size_t>(face), ax = static_cast<std::size_t>(axis);
          const double w = fraction[ax][f];
          s += sgn * (w * u[ax][f] + (1.0 - w) * u_solid[ax][f]);
        }
      out.push_back(s);
    }
  return out;
}

}  // namespace decant::kernels
