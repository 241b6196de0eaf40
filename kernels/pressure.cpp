#include "kernels/pressure.h"

#include "kernels/parallel_range.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>

#include "kernels/error.h"

namespace decant::kernels {



std::size_t PressureWorkspace::memory_bytes() const {
  std::size_t s = row_of_cell.capacity() * 4;
  for (const Level& l : levels)
    s += (l.diag.capacity() + l.off.capacity() + l.x.capacity() + l.b.capacity() + l.r.capacity()) * 8 +
         (l.nbr.capacity() + l.red.capacity() + l.black.capacity() + l.parent.capacity() +
          l.child_start.capacity() + l.children.capacity()) * 4 +
         l.coord.capacity() * sizeof(Int3) + l.color.capacity();
  return s;
}

namespace {

using Level = PressureWorkspace::Level;
constexpr std::size_t kChunk = 4096;


// Sum of f(i) over [0, n): fixed chunks summed in order, so the same for any thread count.
template <class F>
double det_sum(std::size_t n, bool threaded, F&& f) {
  const std::size_t nchunks = (n + kChunk - 1) / kChunk;
  std::vector<double> part(nchunks, 0.0);
  for_range(nchunks, 1, threaded, [&](std::size_t c0, std::size_t c1) {
    for (std::size_t c = c0; c < c1; ++c) {
      double s = 0;
      const std::size_t e = std::min(n, (c + 1) * kChunk);
      for (std::size_t i = c * kChunk; i < e; ++i) s += f(i);
      part[c] = s;
    }
  });
  double s = 0;
  for (double p : part) s += p;
  return s;
}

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

double ghost(double q_liquid, double phi_liquid, double phi_air, double theta_min) {
  const double theta = std::max(phi_liquid / (phi_liquid - phi_air), theta_min);
  return q_liquid * (theta - 1.0) / theta;
}

void matvec(const Level& L, const std::vector<double>& x, std::vector<double>& y, bool threaded) {
  for_range(L.n, 2048, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t i = a; i < b; ++i) {
      double s = L.diag[i] * x[i];
      for (int d = 0; d < 6; ++d) {
        const int32_t j = L.nbr[6 * i + static_cast<std::size_t>(d)];
        if (j >= 0) s += L.off[6 * i + static_cast<std::size_t>(d)] * x[static_cast<std::size_t>(j)];
      }
      y[i] = s;
    }
  });
}

void sweep(Level& L, const std::vector<int32_t>& rows, bool threaded) {
  for_range(rows.size(), 2048, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t k = a; k < b; ++k) {
      const std::size_t i = static_cast<std::size_t>(rows[k]);
      double s = L.b[i];
      for (int d = 0; d < 6; ++d) {
        const int32_t j = L.nbr[6 * i + static_cast<std::size_t>(d)];
        if (j >= 0) s -= L.off[6 * i + static_cast<std::size_t>(d)] * L.x[static_cast<std::size_t>(j)];
      }
      L.x[i] = s / L.diag[i];
    }
  });
}

void finish_level(Level& L) {
  L.color.resize(L.n);
  L.red.clear();
  L.black.clear();
  for (std::size_t i = 0; i < L.n; ++i) {
    const Int3 c = L.coord[i];
    L.color[i] = static_cast<uint8_t>((c.x + c.y + c.z) & 1);
    (L.color[i] ? L.black : L.red).push_back(static_cast<int32_t>(i));
  }
  L.x.assign(L.n, 0.0);
  L.b.assign(L.n, 0.0);
  L.r.assign(L.n, 0.0);
}

uint64_t pack(Int3 c) {
  constexpr uint64_t m = (1u << 21) - 1, o = 1u << 20;
  return ((static_cast<uint64_t>(c.x + static_cast<int>(o)) & m) << 42) |
         ((static_cast<uint64_t>(c.y + static_cast<int>(o)) & m) << 21) |
         (static_cast<uint64_t>(c.z + static_cast<int>(o)) & m);
}

// Builds level `fine + 1` by aggregating 2x2x2 cells (piecewise-constant prolongation,
// Galerkin coarse operator P^T A P, which keeps the 7-point shape). False if not worth it.
bool coarsen(std::vector<Level>& levels, std::size_t fine, bool threaded) {
  Level& F = levels[fine];
  std::vector<uint64_t> keys(F.n);
  for (std::size_t i = 0; i < F.n; ++i) keys[i] = pack({F.coord[i].x >> 1, F.coord[i].y >> 1, F.coord[i].z >> 1});
  std::vector<uint64_t> uniq = keys;
  tbb::parallel_sort(uniq.begin(), uniq.end());
  uniq.erase(std::unique(uniq.begin(), uniq.end()), uniq.end());
  if (uniq.size() < 16 || uniq.size() * 10 > F.n * 9) return false;
  if (levels.size() <= fine + 1) levels.emplace_back();
  Level& C = levels[fine + 1];
  Level& Fr = levels[fine];  // emplace_back may have moved F
  C.n = uniq.size();
  Fr.parent.resize(Fr.n);
  for_range(Fr.n, 4096, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t i = a; i < b; ++i)
      Fr.parent[i] = static_cast<int32_t>(std::lower_bound(uniq.begin(), uniq.end(), keys[i]) - uniq.begin());
  });
  // Children lists (stable counting sort by parent).
  C.child_start.assign(C.n + 1, 0);
  for (std::size_t i = 0; i < Fr.n; ++i) ++C.child_start[static_cast<std::size_t>(Fr.parent[i]) + 1];
  for (std::size_t I = 0; I < C.n; ++I) C.child_start[I + 1] += C.child_start[I];
  C.children.resize(Fr.n);
  {
    std::vector<int32_t> cur(C.child_start.begin(), C.child_start.end() - 1);
    for (std::size_t i = 0; i < Fr.n; ++i) C.children[static_cast<std::size_t>(cur[static_cast<std::size_t>(Fr.parent[i])]++)] = static_cast<int32_t>(i);
  }
  C.diag.assign(C.n, 0.0);
  C.off.assign(6 * C.n, 0.0);
  C.nbr.assign(6 * C.n, -1);
  C.coord.resize(C.n);
  for_range(C.n, 1024, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t I = a; I < b; ++I) {
      const int32_t c0 = C.child_start[I];
      const Int3 fc = Fr.coord[static_cast<std::size_t>(C.children[static_cast<std::size_t>(c0)])];
      C.coord[I] = {fc.x >> 1, fc.y >> 1, fc.z >> 1};
      for (int32_t k = c0; k < C.child_start[I + 1]; ++k) {
        const std::size_t i = static_cast<std::size_t>(C.children[static_cast<std::size_t>(k)]);
        C.diag[I] += Fr.diag[i];
        for (int d = 0; d < 6; ++d) {
          const int32_t j = Fr.nbr[6 * i + static_cast<std::size_t>(d)];
          if (j < 0) continue;
          const int32_t J = Fr.parent[static_cast<std::size_t>(j)];
          const double v = Fr.off[6 * i + static_cast<std::size_t>(d)];
          if (static_cast<std::size_t>(J) == I) {
            C.diag[I] += v;
          } else {
            C.off[6 * I + static_cast<std::size_t>(d)] += v;
            C.nbr[6 * I + static_cast<std::size_t>(d)] = J;
          }
        }
      }
      if (C.diag[I] <= 0) C.diag[I] = 1.0;  // a floating aggregate: keep the smoother finite
    }
  });
  finish_level(C);
  return true;
}

void vcycle(std::vector<Level>& levels, std::size_t l, std::size_t nlev, double scale, bool threaded_in) {
  Level& L = levels[l];
  // Coarse levels are small: task overhead exceeds their work, so they run serially (the
  // result is the same either way: red-black sweeps and fixed-order sums).
  const bool threaded = threaded_in && L.n >= 16384;
  std::fill(L.x.begin(), L.x.end(), 0.0);
  if (l + 1 == nlev) {
    for (int k = 0; k < 8; ++k) {
      sweep(L, L.red, threaded);
      sweep(L, L.black, threaded);
    }
    for (int k = 0; k < 8; ++k) {
      sweep(L, L.black, threaded);
      sweep(L, L.red, threaded);
    }
    return;
  }
  for (int k = 0; k < 2; ++k) {
    sweep(L, L.red, threaded);
    sweep(L, L.black, threaded);
  }
  matvec(L, L.x, L.r, threaded);
  for_range(L.n, 4096, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t i = a; i < b; ++i) L.r[i] = L.b[i] - L.r[i];
  });
  Level& C = levels[l + 1];
  for_range(C.n, 2048, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t I = a; I < b; ++I) {
      double s = 0;
      for (int32_t k = C.child_start[I]; k < C.child_start[I + 1]; ++k)
        s += L.r[static_cast<std::size_t>(C.children[static_cast<std::size_t>(k)])];
      C.b[I] = s;
    }
  });
  vcycle(levels, l + 1, nlev, scale, threaded_in);
  Level& L2 = levels[l];
  const Level& C2 = levels[l + 1];
  for_range(L2.n, 4096, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t i = a; i < b; ++i) L2.x[i] += scale * C2.x[static_cast<std::size_t>(L2.parent[i])];
  });
  for (int k = 0; k < 2; ++k) {
    sweep(L2, L2.black, threaded);
    sweep(L2, L2.red, threaded);
  }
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
  // Rows: liquid cells, numbered in block order then voxel order.
  std::vector<uint32_t> count(nb + 1, 0);
  for_range(nb, 4, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t k = a; k < b; ++k) {
      uint32_t n = 0;
      for (int l = 0; l < kBlockVoxels; ++l) n += phi[k * kBlockVoxels + static_cast<std::size_t>(l)] < 0 ? 1 : 0;
      count[k + 1] = n;
    }
  });
  for (std::size_t k = 0; k < nb; ++k) count[k + 1] += count[k];
  const std::size_t n = count[nb];
  ws.row_of_cell.assign(nc, -1);
  if (ws.levels.empty()) ws.levels.emplace_back();
  Level& A = ws.levels[0];
  A.n = n;
  A.coord.resize(n);
  A.diag.assign(n, 0.0);
  A.off.assign(6 * n, 0.0);
  A.nbr.assign(6 * n, -1);
  std::vector<double> rhs(n, 0.0);
  std::vector<int64_t> row_cell(n);
  for_range(nb, 4, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t k = a; k < b; ++k) {
      uint32_t r = count[k];
      const Int3 o = topo.origin(k);
      for (int l = 0; l < kBlockVoxels; ++l) {
        const std::size_t id = k * kBlockVoxels + static_cast<std::size_t>(l);
        if (phi[id] < 0) {
          ws.row_of_cell[id] = static_cast<int32_t>(r);
          const Int3 c = local_coord(l);
          A.coord[r] = {o.x + c.x, o.y + c.y, o.z + c.z};
          row_cell[r] = static_cast<int64_t>(id);
          ++r;
        }
      }
    }
  });
  // Assembly, one row per task item.
  std::vector<double>& rhs_out = rhs;
  for_range(n, 1024, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t r = a; r < b; ++r) {
      const std::size_t id = static_cast<std::size_t>(row_cell[r]);
      const std::size_t blk = id / kBlockVoxels;
      const Int3 c = local_coord(static_cast<int>(id % kBlockVoxels));
      double diag = 0, rhs = 0;
      for (int axis = 0; axis < 3; ++axis)
        for (int sgn = -1; sgn <= 1; sgn += 2) {
          const long nbc = neighbour_cell(topo, blk, c, axis, sgn);
          const long face = sgn < 0 ? static_cast<long>(id) : nbc;
          const int d = 2 * axis + (sgn > 0 ? 1 : 0);
          if (face < 0) continue;  // unallocated neighbour: treated as a closed face
          const std::size_t f = static_cast<std::size_t>(face);
          const double w = fraction[static_cast<std::size_t>(axis)][f];
          rhs -= sgn * (w * u[static_cast<std::size_t>(axis)][f] + (1.0 - w) * u_solid[static_cast<std::size_t>(axis)][f]);
          if (w <= 0) continue;
          const int32_t rn = ws.row_of_cell[static_cast<std::size_t>(nbc)];
          if (rn >= 0) {
            diag += w;
            A.off[6 * r + static_cast<std::size_t>(d)] = -w;
            A.nbr[6 * r + static_cast<std::size_t>(d)] = rn;
          } else {
            const double theta = std::max(phi[id] / (phi[id] - static_cast<double>(phi[static_cast<std::size_t>(nbc)])), opt.theta_min);
            diag += w / theta;
          }
        }
      if (diag <= 0) {  // enclosed in solid: decoupled, q = 0
        diag = 1;
        rhs = 0;
      }
      A.diag[r] = diag;
      rhs_out[r] = rhs;
    }
  });
  finish_level(A);
  PressureResult res;
  res.unknowns = n;
  // Hierarchy.
  std::size_t nlev = 1;
  if (opt.preconditioner == Preconditioner::kMultigrid && n > 0) {
    while (nlev < 16 && coarsen(ws.levels, nlev - 1, threaded)) ++nlev;
  }
  res.levels = static_cast<int>(nlev);
  Level& F = ws.levels[0];
  std::vector<double> x(n, 0.0), r = rhs, z(n), p(n), Ap(n);
  const double bnorm = std::sqrt(det_sum(n, threaded, [&](std::size_t i) { return rhs[i] * rhs[i]; }));
  auto precondition = [&](const std::vector<double>& in, std::vector<double>& out) {
    if (opt.preconditioner == Preconditioner::kJacobi) {
      for_range(n, 4096, threaded, [&](std::size_t a, std::size_t b) {
        for (std::size_t i = a; i < b; ++i) out[i] = in[i] / F.diag[i];
      });
      return;
    }
    F.b = in;
    vcycle(ws.levels, 0, nlev, opt.coarse_scale, threaded);
    out = ws.levels[0].x;
  };
  if (bnorm > 0) {
    precondition(r, z);
    p = z;
    double rz = det_sum(n, threaded, [&](std::size_t i) { return r[i] * z[i]; });
    double rnorm = bnorm;
    int it = 0;
    while (it < opt.max_iterations) {
      matvec(ws.levels[0], p, Ap, threaded);
      const double pAp = det_sum(n, threaded, [&](std::size_t i) { return p[i] * Ap[i]; });
      if (!(pAp > 0)) break;
      const double alpha = rz / pAp;
      for_range(n, 4096, threaded, [&](std::size_t a, std::size_t b) {
        for (std::size_t i = a; i < b; ++i) {
          x[i] += alpha * p[i];
          r[i] -= alpha * Ap[i];
        }
      });
      ++it;
      rnorm = std::sqrt(det_sum(n, threaded, [&](std::size_t i) { return r[i] * r[i]; }));
      if (rnorm <= opt.tolerance * bnorm) break;
      precondition(r, z);
      const double rz_new = det_sum(n, threaded, [&](std::size_t i) { return r[i] * z[i]; });
      const double beta = rz_new / rz;
      rz = rz_new;
      for_range(n, 4096, threaded, [&](std::size_t a, std::size_t b) {
        for (std::size_t i = a; i < b; ++i) p[i] = z[i] + beta * p[i];
      });
    }
    res.iterations = it;
    res.residual = rnorm / bnorm;
  }
  // Pressure per cell and the gradient update on the faces.
  pressure.assign(nc, 0.0f);
  for (int a = 0; a < 3; ++a) valid[static_cast<std::size_t>(a)].assign(nc, 0);
  for_range(n, 4096, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t i = a; i < b; ++i) pressure[static_cast<std::size_t>(row_cell[i])] = static_cast<float>(x[i]);
  });
  for_range(nb, 4, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t k = a; k < b; ++k)
      for (int l = 0; l < kBlockVoxels; ++l) {
        const std::size_t id = k * kBlockVoxels + static_cast<std::size_t>(l);
        const Int3 c = local_coord(l);
        const int32_t ru = ws.row_of_cell[id];
        for (int axis = 0; axis < 3; ++axis) {
          const std::size_t ax = static_cast<std::size_t>(axis);
          const long lo = neighbour_cell(topo, k, c, axis, -1);
          const int32_t rl = lo >= 0 ? ws.row_of_cell[static_cast<std::size_t>(lo)] : -1;
          const float w = fraction[ax][id];
          if (w <= 0 || (ru < 0 && rl < 0) || lo < 0) continue;
          const double qu = ru >= 0 ? x[static_cast<std::size_t>(ru)]
                                    : ghost(x[static_cast<std::size_t>(rl)], phi[static_cast<std::size_t>(lo)], phi[id], opt.theta_min);
          const double ql = rl >= 0 ? x[static_cast<std::size_t>(rl)]
                                    : ghost(x[static_cast<std::size_t>(ru)], phi[id], phi[static_cast<std::size_t>(lo)], opt.theta_min);
          u[ax][id] = static_cast<float>(u[ax][id] - (qu - ql));
          valid[ax][id] = 1;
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
  for (int layer = 0; layer < layers; ++layer) {
    next = mask;
    for_range(nb, 4, threaded, [&](std::size_t a, std::size_t b) {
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
