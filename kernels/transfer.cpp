#include "kernels/transfer.h"

#include "kernels/parallel_range.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <utility>

#include "kernels/error.h"
#include "kernels/truncating_floor.h"

namespace decant::kernels {
namespace {


inline int ifloor(double v) { return static_cast<int>(std::floor(v)); }
// The cell floors use truncating_floor (kernels/truncating_floor.h): every use below takes
// g - floor(g) as a trilinear weight, and the sign of a zero weight changes no sum that
// starts at +0, so the results are bitwise those of std::floor.
// Block offset (-1, 0, 1) of a halo coordinate h in [-1, 8] relative to a block.
inline int halo_block(int h) { return h < 0 ? -1 : (h >= kBlockDim ? 1 : 0); }


}  // namespace

void particle_cells(double h, std::span<const Vec3f> pos, std::vector<Int3>& cells, bool threaded) {
  cells.resize(pos.size());
  const double inv = 1.0 / h;
  for_range(pos.size(), 4096, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t i = a; i < b; ++i)
      cells[i] = {ifloor(pos[i].x * inv), ifloor(pos[i].y * inv), ifloor(pos[i].z * inv)};
  });
}

void bin_particles(const SparseTopology& topo, double h, std::span<const Vec3f> pos,
                   std::span<const Vec3f> vel, ParticleBins& bins, bool threaded) {
  std::vector<Int3> cells;
  particle_cells(h, pos, cells, threaded);
  bin_particles(topo, cells, pos, vel, bins, threaded);
}

void bin_particles(const SparseTopology& topo, std::span<const Int3> cells, std::span<const Vec3f> pos,
                   std::span<const Vec3f> vel, ParticleBins& bins, bool threaded) {
  const std::size_t n = pos.size();
  DECANT_CHECK(cells.size() == n && vel.size() == n, "bin_particles: expected ", n, " cells and velocities, got ",
               cells.size(), " cells, ", vel.size(), " velocities");
  // Stable counting sort by cell in three parallel passes: (1) each fixed chunk of
  // particles finds its particles' blocks and counts them per block; (2) each chunk
  // scatters its particles to its own offsets within each block (chunks in order, so the
  // particles of a block stay in index order); (3) each block sorts its particles by local
  // cell (512 bins) and copies their positions and velocities into bin order. The result
  // is the single stable counting sort by global cell (ties by index) it replaces: the
  // same arrays for any thread count (test Bins.StableSortByCell). Chunks of 4096 split
  // the dam break's 105k particles into 26 parts (16384 gave 7: 4 against 3 on 2 threads);
  // the cells come from the topology node, and a particle in the block of the one before
  // it (the common case) takes no table look-up. Before (dam break, 105k particles,
  // alternating 1/2 threads in one process): 2.5-3.5 ms on 1 thread, 1.5 ms on 2.
  const std::size_t nb = topo.num_blocks(), nc = topo.num_cells();
  constexpr std::size_t kChunk = 4096;
  const std::size_t nk = std::max<std::size_t>(1, (n + kChunk - 1) / kChunk);
  bins.block.resize(n);
  bins.cell.resize(n);
  bins.chunk_offset.assign(nk * nb, 0);
  bins.block_start.resize(nb + 1);
  for_range(nk, 1, threaded, [&](std::size_t k0, std::size_t k1) {
    for (std::size_t k = k0; k < k1; ++k) {
      uint32_t* cnt = &bins.chunk_offset[k * nb];
      int last = -1;
      Int3 last_bc{0, 0, 0};
      for (std::size_t i = k * kChunk, e = std::min(n, (k + 1) * kChunk); i < e; ++i) {
        const Int3 c = cells[i];
        const Int3 bc{block_of(c.x), block_of(c.y), block_of(c.z)};
        if (last < 0 || !(bc == last_bc)) {
          const long id = topo.cell_index(c, last);
          DECANT_CHECK(id >= 0, "bin_particles: particle ", i, " at (", pos[i].x, ", ", pos[i].y, ", ", pos[i].z,
                       ") lies in no allocated block");
          last = static_cast<int>(id / kBlockVoxels);
          last_bc = bc;
        }
        bins.block[i] = last;
        bins.cell[i] = static_cast<uint32_t>(static_cast<std::size_t>(last) * kBlockVoxels +
                                             static_cast<std::size_t>(local_index(c.x, c.y, c.z)));
        ++cnt[static_cast<std::size_t>(last)];
      }
    }
  });
  uint32_t running = 0;
  for (std::size_t b = 0; b < nb; ++b) {
    bins.block_start[b] = running;
    for (std::size_t k = 0; k < nk; ++k) {
      const uint32_t c = bins.chunk_offset[k * nb + b];
      bins.chunk_offset[k * nb + b] = running;
      running += c;
    }
  }
  bins.block_start[nb] = running;
  bins.order.resize(n);
  bins.by_block.resize(n);
  for_range(nk, 1, threaded, [&](std::size_t k0, std::size_t k1) {
    for (std::size_t k = k0; k < k1; ++k) {
      uint32_t* cur = &bins.chunk_offset[k * nb];
      for (std::size_t i = k * kChunk, e = std::min(n, (k + 1) * kChunk); i < e; ++i)
        bins.by_block[cur[static_cast<std::size_t>(bins.block[i])]++] = static_cast<uint32_t>(i);
    }
  });
  bins.cell_start.resize(nc + 1);
  bins.sorted_pos.resize(3 * n);
  bins.sorted_vel.resize(3 * n);
  for_range(nb, 4, threaded, [&](std::size_t b0, std::size_t b1) {
    std::array<uint32_t, kBlockVoxels + 1> cur;
    for (std::size_t b = b0; b < b1; ++b) {
      const uint32_t s0 = bins.block_start[b], s1 = bins.block_start[b + 1];
      const uint32_t first = static_cast<uint32_t>(b * kBlockVoxels);
      cur.fill(0);
      for (uint32_t s = s0; s < s1; ++s) ++cur[bins.cell[bins.by_block[s]] - first + 1];
      cur[0] = s0;
      for (int l = 0; l < kBlockVoxels; ++l) cur[static_cast<std::size_t>(l) + 1] += cur[static_cast<std::size_t>(l)];
      std::copy(cur.begin(), cur.end() - 1, bins.cell_start.begin() + static_cast<long>(first));
      for (uint32_t s = s0; s < s1; ++s) {
        const uint32_t i = bins.by_block[s];
        const uint32_t t = cur[bins.cell[i] - first]++;
        bins.order[t] = i;
        bins.sorted_pos[3 * t] = pos[i].x;
        bins.sorted_pos[3 * t + 1] = pos[i].y;
        bins.sorted_pos[3 * t + 2] = pos[i].z;
        bins.sorted_vel[3 * t] = vel[i].x;
        bins.sorted_vel[3 * t + 1] = vel[i].y;
        bins.sorted_vel[3 * t + 2] = vel[i].z;
      }
    }
  });
  bins.cell_start[nc] = static_cast<uint32_t>(n);
}

namespace {

// Particle ranges of the 10^3 cells around a block (its own 8^3 and a one-cell halo).
struct Halo {
  uint32_t begin[1000], end[1000];
  static int index(int x, int y, int z) { return ((x + 1) * 10 + (y + 1)) * 10 + (z + 1); }
  void load(const SparseTopology& topo, const ParticleBins& bins, std::size_t b) {
    for (int x = -1; x <= kBlockDim; ++x)
      for (int y = -1; y <= kBlockDim; ++y)
        for (int z = -1; z <= kBlockDim; ++z) {
          const int k = index(x, y, z);
          const int nb = topo.neighbour(b, halo_block(x), halo_block(y), halo_block(z));
          if (nb < 0) {
            begin[k] = end[k] = 0;
            continue;
          }
          const std::size_t id = static_cast<std::size_t>(nb) * kBlockVoxels +
                                 static_cast<std::size_t>(local_index(x, y, z));
          begin[k] = bins.cell_start[id];
          end[k] = bins.cell_start[id + 1];
        }
  }
};

}  // namespace

namespace {

// Indices and trilinear weights of the 8 faces around a point for one component. Corner k
// is (dx, dy, dz) = (k >> 2, (k >> 1) & 1, k & 1); id -1: the block is not allocated.
struct Stencil {
  long id[8];
  float w[8];
};

// The point in voxel units, per axis, for both staggerings: faces normal to the axis sit
// at integer coordinates (base bi, fraction fi), the other components' faces at
// half-integers (bh, fh). Computed once per point and shared by the three components
// (the old per-component double-precision stencil was G2P's and advection's main cost).
struct PointCoords {
  int bi[3], bh[3];
  float fi[3], fh[3];
};

inline void point_coords(const Vec3f& x, double inv_h, PointCoords& pc) {
  for (int ax = 0; ax < 3; ++ax) {
    const double g = x[ax] * inv_h;
    const double fl = truncating_floor(g), flh = truncating_floor(g - 0.5);
    pc.bi[ax] = static_cast<int>(fl);
    pc.fi[ax] = static_cast<float>(g - fl);
    pc.bh[ax] = static_cast<int>(flh);
    pc.fh[ax] = static_cast<float>(g - 0.5 - flh);
  }
}

// The stencil of component a. `hint` is a block within one block (per axis) of every
// corner, with block coordinate hb; corners are resolved through its 27-neighbour table.
// When all 8 corners lie in one block (7 times in 8 per axis) one table read serves all.
inline void stencil_of(const SparseTopology& topo, int hint, const int hb[3], const PointCoords& pc, int a,
                       Stencil& st) {
  int base[3];
  float f[3];
  for (int ax = 0; ax < 3; ++ax) {
    base[ax] = ax == a ? pc.bi[ax] : pc.bh[ax];
    f[ax] = ax == a ? pc.fi[ax] : pc.fh[ax];
  }
  const float wx[2] = {1.0f - f[0], f[0]}, wy[2] = {1.0f - f[1], f[1]}, wz[2] = {1.0f - f[2], f[2]};
  for (int k = 0; k < 8; ++k) st.w[k] = wx[k >> 2] * wy[(k >> 1) & 1] * wz[k & 1];
  int off[3][2], loc[3][2];
  bool near = hint >= 0, single = true;
  for (int ax = 0; ax < 3; ++ax)
    for (int d = 0; d < 2; ++d) {
      const int c = base[ax] + d;
      off[ax][d] = block_of(c) - hb[ax];
      loc[ax][d] = c & 7;
      near = near && off[ax][d] >= -1 && off[ax][d] <= 1;
    }
  for (int ax = 0; ax < 3; ++ax) single = single && off[ax][0] == off[ax][1];
  if (near && single) {
    const int b = topo.neighbour(static_cast<std::size_t>(hint), off[0][0], off[1][0], off[2][0]);
    if (b < 0) {
      for (long& id : st.id) id = -1;
      return;
    }
    const long b0 = static_cast<long>(b) * kBlockVoxels + local_index(loc[0][0], loc[1][0], loc[2][0]);
    // local_index: x << 6 | y << 3 | z, so the corners are b0 + {0, 1, 8, 9, 64, 65, 72, 73}.
    for (int k = 0; k < 8; ++k) st.id[k] = b0 + ((k >> 2) << 6) + (((k >> 1) & 1) << 3) + (k & 1);
    return;
  }
  for (int k = 0; k < 8; ++k) {
    const int dx = k >> 2, dy = (k >> 1) & 1, dz = k & 1;
    int b;
    if (near)
      b = topo.neighbour(static_cast<std::size_t>(hint), off[0][dx], off[1][dy], off[2][dz]);
    else
      b = topo.find_block({block_of(base[0] + dx), block_of(base[1] + dy), block_of(base[2] + dz)});
    st.id[k] = b < 0 ? -1 : static_cast<long>(b) * kBlockVoxels + local_index(loc[0][dx], loc[1][dy], loc[2][dz]);
  }
}

inline void hint_block(const SparseTopology& topo, int hint, int hb[3]) {
  hb[0] = hb[1] = hb[2] = 0;
  if (hint < 0) return;
  const Int3 o = topo.origin(static_cast<std::size_t>(hint));
  hb[0] = o.x >> kBlockLog2;
  hb[1] = o.y >> kBlockLog2;
  hb[2] = o.z >> kBlockLog2;
}

inline float apply_stencil(const Stencil& st, const std::vector<float>& u) {
  float acc = 0;
  for (int k = 0; k < 8; ++k)
    if (st.id[k] >= 0) acc += st.w[k] * u[static_cast<std::size_t>(st.id[k])];
  return acc;
}

// Both fields through one stencil.
inline void apply_stencil2(const Stencil& st, const std::vector<float>& u, const std::vector<float>& v, float& su,
                           float& sv) {
  float a = 0, b = 0;
  for (int k = 0; k < 8; ++k)
    if (st.id[k] >= 0) {
      const std::size_t i = static_cast<std::size_t>(st.id[k]);
      a += st.w[k] * u[i];
      b += st.w[k] * v[i];
    }
  su = a;
  sv = b;
}

}  // namespace

Vec3f sample_faces(const SparseTopology& topo, double h, const FaceArrays& u, Vec3f x, int hint) {
  PointCoords pc;
  point_coords(x, 1.0 / h, pc);
  int hb[3];
  hint_block(topo, hint, hb);
  Vec3f out;
  Stencil st;
  for (int a = 0; a < 3; ++a) {
    stencil_of(topo, hint, hb, pc, a, st);
    out[a] = apply_stencil(st, u[static_cast<std::size_t>(a)]);
  }
  return out;
}

namespace {

// The face values of one block and a margin of M cells around it, copied into a dense
// (8 + 2M)^3 window, so that a particle's 8 corners are 8 fixed offsets from one index:
// no per-corner block lookup and no branch on a missing block (those faces read 0, which
// adds +0 to a sum that starts at +0: the same float as skipping them). Measured on the
// dam break at 105k particles (perf, 2 threads): G2P and advection were 17% and 15% of
// the step's CPU through the per-corner lookups of stencil_of.
template <int M>
struct Window {
  static constexpr int D = kBlockDim + 2 * M;
  static constexpr int N = D * D * D;
  static constexpr int index(int x, int y, int z) { return ((x + M) * D + (y + M)) * D + (z + M); }
  // Offsets of corner k = (dx, dy, dz) = (k >> 2, (k >> 1) & 1, k & 1) from corner 0.
  static constexpr int corner(int k) { return (k >> 2) * D * D + ((k >> 1) & 1) * D + (k & 1); }
};

template <int M, class T>
void load_window(const SparseTopology& topo, std::size_t b, const T* src, T* dst) {
  using W = Window<M>;
  for (int x = -M; x < kBlockDim + M; ++x)
    for (int y = -M; y < kBlockDim + M; ++y) {
      T* row = dst + W::index(x, y, -M);
      for (int seg = -1; seg <= 1; ++seg) {
        const int z0 = seg < 0 ? -M : (seg == 0 ? 0 : kBlockDim), z1 = seg < 0 ? 0 : (seg == 0 ? kBlockDim : kBlockDim + M);
        const int nb = topo.neighbour(b, halo_block(x), halo_block(y), seg);
        if (nb < 0) {
          for (int z = z0; z < z1; ++z) row[z + M] = T{};
          continue;
        }
        const T* s = src + static_cast<std::size_t>(nb) * kBlockVoxels + static_cast<std::size_t>(local_index(x, y, 0));
        for (int z = z0; z < z1; ++z) row[z + M] = s[z & 7];
      }
    }
}

// Component a's stencil inside the window of the block with origin `org`: the index of
// corner 0 and the 8 trilinear weights (the same products, in the same order, as
// stencil_of), or false if a corner lies outside the window.
template <int M>
inline bool window_stencil(const PointCoords& pc, const Int3& org, int a, int& l0, float w[8]) {
  const int o[3] = {org.x, org.y, org.z};
  int base[3];
  float f[3];
  for (int ax = 0; ax < 3; ++ax) {
    base[ax] = (ax == a ? pc.bi[ax] : pc.bh[ax]) - o[ax];
    f[ax] = ax == a ? pc.fi[ax] : pc.fh[ax];
    if (base[ax] < -M || base[ax] > kBlockDim + M - 2) return false;
  }
  const float wx[2] = {1.0f - f[0], f[0]}, wy[2] = {1.0f - f[1], f[1]}, wz[2] = {1.0f - f[2], f[2]};
  for (int k = 0; k < 8; ++k) w[k] = wx[k >> 2] * wy[(k >> 1) & 1] * wz[k & 1];
  l0 = Window<M>::index(base[0], base[1], base[2]);
  return true;
}

// Particles of block b: its cells are consecutive in the bins, so they are one range.
inline std::pair<uint32_t, uint32_t> block_particles(const ParticleBins& bins, std::size_t b) {
  return {bins.cell_start[b * kBlockVoxels], bins.cell_start[(b + 1) * kBlockVoxels]};
}

}  // namespace

// P2G in two parallel passes, no atomics. (1) Each block with particles scatters them
// into its own window (margin 1: a particle's 8 corners never leave it, so there is no
// range test), summing in bin order. (2) Each block gathers its faces from the windows
// that cover them (its own and its 26 neighbours'), taken in colour order, the colour of a
// block being the parity of its block coordinates (x << 2 | y << 1 | z): a face is covered
// by at most one block of each colour (the blocks covering it form a 2 x 2 x 2 group),
// so every face's sum has a fixed order, the same for any thread count, and it is the
// order of the colour-phase version this replaces (8 phases, one per colour, each adding
// its blocks' windows into the arrays): bitwise the same result (test
// ParticlesToGrid.SameSumsAsColourPhases). The 8 phases had few blocks each (the dam
// break: about 20 per colour for 2 threads) and a barrier between them.
// The gather pass also divides (u = sum(w v) / sum(w)) and writes every face, so there is
// no separate clearing or division pass.
// The gather it replaces (each block reading the particles of its 10^3 cells: every
// particle visited about twice, each corner range-tested) was 15% of the dam break's CPU
// (perf, 105k particles, 2 threads).
void particles_to_grid(const SparseTopology& topo, double h, const ParticleBins& bins,
                       FaceArrays& u, FaceArrays& weight, bool threaded, P2GWorkspace* workspace) {
  using W = Window<1>;
  constexpr std::size_t kWin = 6 * static_cast<std::size_t>(W::N);  // num and den, 3 components
  const std::size_t nc = topo.num_cells(), nb = topo.num_blocks();
  for (int a = 0; a < 3; ++a) {
    u[a].resize(nc);
    weight[a].resize(nc);
  }
  P2GWorkspace local;
  P2GWorkspace& ws = workspace ? *workspace : local;
  ws.slot.assign(nb, -1);
  ws.blocks.clear();
  for (std::size_t b = 0; b < nb; ++b) {
    const auto [s0, s1] = block_particles(bins, b);
    if (s0 == s1) continue;
    ws.slot[b] = static_cast<int32_t>(ws.blocks.size());
    ws.blocks.push_back(static_cast<uint32_t>(b));
  }
  ws.windows.resize(ws.blocks.size() * kWin);
  const double inv = 1.0 / h;
  // (1) Scatter.
  for_range(ws.blocks.size(), 1, threaded, [&](std::size_t k0, std::size_t k1) {
    for (std::size_t k = k0; k < k1; ++k) {
      const std::size_t b = ws.blocks[k];
      float* win = ws.windows.data() + k * kWin;
      std::fill(win, win + kWin, 0.0f);
      const Int3 o = topo.origin(b);
      const double org[3] = {static_cast<double>(o.x), static_cast<double>(o.y), static_cast<double>(o.z)};
      const auto [s0, s1] = block_particles(bins, b);
      for (uint32_t s = s0; s < s1; ++s) {
        const float* p = &bins.sorted_pos[3 * s];
        const float* v = &bins.sorted_vel[3 * s];
        // Block-local voxel coordinates for both staggerings (see PointCoords): integer
        // along the component's axis (0..7 for a particle of this block), half-integer
        // across it (-1..7).
        int bi[3], bh[3];
        float fi[3], fh[3];
        for (int ax = 0; ax < 3; ++ax) {
          const double g = p[ax] * inv - org[ax];
          const double fl = truncating_floor(g), flh = truncating_floor(g - 0.5);
          bi[ax] = static_cast<int>(fl);
          fi[ax] = static_cast<float>(g - fl);
          bh[ax] = static_cast<int>(flh);
          fh[ax] = static_cast<float>(g - 0.5 - flh);
        }
        for (int a = 0; a < 3; ++a) {
          int base[3];
          float f[3];
          for (int ax = 0; ax < 3; ++ax) {
            base[ax] = std::clamp(ax == a ? bi[ax] : bh[ax], -1, kBlockDim - 1);  // clamp: float rounding only
            f[ax] = ax == a ? fi[ax] : fh[ax];
          }
          const float wx[2] = {1.0f - f[0], f[0]}, wy[2] = {1.0f - f[1], f[1]}, wz[2] = {1.0f - f[2], f[2]};
          float* na = win + static_cast<std::size_t>(a) * W::N;
          float* da = win + static_cast<std::size_t>(3 + a) * W::N;
          const float va = v[a];
          const int l0 = W::index(base[0], base[1], base[2]);
#if defined(__SSE2__)
          // The 8 corners as two vectors of 4 (dx = 0, 1; lanes (dy, dz) = 00, 01, 10, 11: two
          // pairs of neighbouring floats each), loaded and stored in 8-byte halves: every
          // address still takes this particle's w v and w once, after the previous particle's,
          // with w = (wx wy) wz: the same floats as the scalar loop below. Dam break 105k,
          // 1 thread pinned, decant_engine_bench BM_ParticlesToGrid: 6.01 -> 3.92 ms (two
          // builds run 40 minutes apart); the engine's node against 6f68266 in one lock hold
          // (3 pairs): 6.10 against 7.30 ms.
          const __m128 wyv = _mm_setr_ps(wy[0], wy[0], wy[1], wy[1]);
          const __m128 wzv = _mm_setr_ps(wz[0], wz[1], wz[0], wz[1]);
          const __m128 vav = _mm_set1_ps(va);
          for (int dx = 0; dx < 2; ++dx) {
            const __m128 w = _mm_mul_ps(_mm_mul_ps(_mm_set1_ps(wx[dx]), wyv), wzv);
            float* n0 = na + l0 + W::corner(4 * dx);
            float* d0 = da + l0 + W::corner(4 * dx);
            __m128 nv = _mm_loadl_pi(_mm_setzero_ps(), reinterpret_cast<const __m64*>(n0));
            nv = _mm_loadh_pi(nv, reinterpret_cast<const __m64*>(n0 + W::D));
            __m128 dv = _mm_loadl_pi(_mm_setzero_ps(), reinterpret_cast<const __m64*>(d0));
            dv = _mm_loadh_pi(dv, reinterpret_cast<const __m64*>(d0 + W::D));
            nv = _mm_add_ps(nv, _mm_mul_ps(w, vav));
            dv = _mm_add_ps(dv, w);
            _mm_storel_pi(reinterpret_cast<__m64*>(n0), nv);
            _mm_storeh_pi(reinterpret_cast<__m64*>(n0 + W::D), nv);
            _mm_storel_pi(reinterpret_cast<__m64*>(d0), dv);
            _mm_storeh_pi(reinterpret_cast<__m64*>(d0 + W::D), dv);
          }
#else
          for (int c = 0; c < 8; ++c) {
            const int l = l0 + W::corner(c);
            const float w = wx[c >> 2] * wy[(c >> 1) & 1] * wz[c & 1];
            na[l] += w * va;
            da[l] += w;
          }
#endif
        }
      }
    }
  });
  // (2) Gather, in colour order, and divide.
  for_range(nb, 4, threaded, [&](std::size_t b0, std::size_t b1) {
    for (std::size_t b = b0; b < b1; ++b) {
      float* num[3];
      float* den[3];
      for (std::size_t a = 0; a < 3; ++a) {
        num[a] = u[a].data() + b * kBlockVoxels;
        den[a] = weight[a].data() + b * kBlockVoxels;
        std::fill(num[a], num[a] + kBlockVoxels, 0.0f);
        std::fill(den[a], den[a] + kBlockVoxels, 0.0f);
      }
      const Int3 o = topo.origin(b);
      const int par[3] = {(o.x >> 3) & 1, (o.y >> 3) & 1, (o.z >> 3) & 1};
      for (int colour = 0; colour < 8; ++colour) {
        const int want[3] = {colour >> 2 & 1, colour >> 1 & 1, colour & 1};
        // Offsets of this colour: 0 along an axis of equal parity, else -1 and +1.
        int offs[3][2], noff[3];
        for (int ax = 0; ax < 3; ++ax) {
          if (want[ax] == par[ax]) {
            offs[ax][0] = 0;
            noff[ax] = 1;
          } else {
            offs[ax][0] = -1;
            offs[ax][1] = 1;
            noff[ax] = 2;
          }
        }
        for (int i = 0; i < noff[0]; ++i)
          for (int j = 0; j < noff[1]; ++j)
            for (int k = 0; k < noff[2]; ++k) {
              const int d[3] = {offs[0][i], offs[1][j], offs[2][k]};
              const int nbk = topo.neighbour(b, d[0], d[1], d[2]);
              if (nbk < 0 || ws.slot[static_cast<std::size_t>(nbk)] < 0) continue;
              const float* win = ws.windows.data() + static_cast<std::size_t>(ws.slot[static_cast<std::size_t>(nbk)]) * kWin;
              // This block's cells that the neighbour's window covers: all along an axis
              // of offset 0, the first layer for -1 (the neighbour's cell 8), the last for +1.
              int lo[3], hi[3];
              for (int ax = 0; ax < 3; ++ax) {
                lo[ax] = d[ax] > 0 ? kBlockDim - 1 : 0;
                hi[ax] = d[ax] < 0 ? 0 : kBlockDim - 1;
              }
              for (std::size_t a = 0; a < 6; ++a) {
                const float* src = win + a * W::N;
                float* dst = a < 3 ? num[a] : den[a - 3];
                for (int x = lo[0]; x <= hi[0]; ++x)
                  for (int y = lo[1]; y <= hi[1]; ++y) {
                    const int srow = W::index(x - kBlockDim * d[0], y - kBlockDim * d[1], 0) - kBlockDim * d[2];
                    float* drow = dst + local_index(x, y, 0);
                    for (int z = lo[2]; z <= hi[2]; ++z) drow[z] += src[srow + z];
                  }
              }
            }
      }
      for (std::size_t a = 0; a < 3; ++a)
        for (int l = 0; l < kBlockVoxels; ++l) {
          const float dd = den[a][l];
          num[a][l] = dd > 0 ? num[a][l] / dd : 0.0f;
        }
    }
  });
}

std::size_t P2GWorkspace::memory_bytes() const {
  return windows.capacity() * sizeof(float) + (slot.capacity() + blocks.capacity()) * 4;
}

// G2P and advection walk the blocks and, in each, its particles in bin order (sorted by
// cell), reading the grid through the block's window; each particle is written once, at
// its own index, so the result is the same in any order and for any thread count. A
// stencil that leaves the window (an RK2 midpoint more than a cell outside the block)
// takes the general lookup (stencil_of), which gives the same floats.
void grid_to_particles(const SparseTopology& topo, double h, const ParticleBins& bins,
                       const FaceArrays& u_new, const FaceArrays& u_old, float flip,
                       std::span<const Vec3f> pos, std::span<Vec3f> vel, std::span<Vec3f> grid_vel,
                       bool threaded, const FaceFlags* boundary) {
  using W = Window<1>;
  const double inv = 1.0 / h;
  DECANT_CHECK(pos.size() == bins.order.size() && vel.size() == pos.size() && grid_vel.size() == pos.size(),
               "grid_to_particles: expected ", bins.order.size(), " binned particles, got ", pos.size(),
               " positions, ", vel.size(), " velocities, ", grid_vel.size(), " grid velocities");
  struct Buffers {
    float un[3][W::N], uo[3][W::N];
    uint8_t bd[3][W::N];
  };
  for_range(topo.num_blocks(), 1, threaded, [&](std::size_t b0, std::size_t b1) {
    auto win = std::make_unique<Buffers>();
    Stencil st;
    PointCoords pc;
    for (std::size_t b = b0; b < b1; ++b) {
      const auto [s0, s1] = block_particles(bins, b);
      if (s0 == s1) continue;
      for (std::size_t c = 0; c < 3; ++c) {
        load_window<1>(topo, b, u_new[c].data(), win->un[c]);
        load_window<1>(topo, b, u_old[c].data(), win->uo[c]);
        if (boundary != nullptr) load_window<1>(topo, b, (*boundary)[c].data(), win->bd[c]);
      }
      const Int3 org = topo.origin(b);
      const int hint = static_cast<int>(b);
      int hb[3];
      hint_block(topo, hint, hb);
      for (uint32_t s = s0; s < s1; ++s) {
        const std::size_t i = bins.order[s];
        // The binned copies (bins.sorted_pos/vel: the same floats as pos[i], vel[i]) are
        // read in sequence; pos[i] and vel[i] through `order` were cache misses (perf
        // annotate: the two loads were 29% of G2P's samples).
        const Vec3f x{bins.sorted_pos[3 * s], bins.sorted_pos[3 * s + 1], bins.sorted_pos[3 * s + 2]};
        const Vec3f v0{bins.sorted_vel[3 * s], bins.sorted_vel[3 * s + 1], bins.sorted_vel[3 * s + 2]};
        point_coords(x, inv, pc);
        Vec3f un, uo, fl{flip, flip, flip};
        for (int c = 0; c < 3; ++c) {  // one stencil, two fields
          const std::size_t cc = static_cast<std::size_t>(c);
          int l0;
          float w[8];
          if (window_stencil<1>(pc, org, c, l0, w)) {
            float a = 0, bsum = 0;
            bool touched = false;
            for (int k = 0; k < 8; ++k) {
              const int l = l0 + W::corner(k);
              a += w[k] * win->un[c][l];
              bsum += w[k] * win->uo[c][l];
              touched = touched || win->bd[c][l] != 0;
            }
            un[c] = a;
            uo[c] = bsum;
            if (boundary != nullptr && touched) fl[c] = 0.0f;
            continue;
          }
          stencil_of(topo, hint, hb, pc, c, st);
          apply_stencil2(st, u_new[cc], u_old[cc], un[c], uo[c]);
          if (boundary != nullptr) {
            const std::vector<uint8_t>& bd = (*boundary)[cc];
            for (int k = 0; k < 8; ++k)
              if (st.id[k] >= 0 && bd[static_cast<std::size_t>(st.id[k])]) fl[c] = 0.0f;
          }
        }
        // One touched boundary face makes the whole particle PIC: the normal component alone
        // was not enough (the tilted-cup pour still reached 775 m/s at step 190).
        const float f = std::min(fl[0], std::min(fl[1], fl[2]));
        Vec3f out;
        for (int c = 0; c < 3; ++c) out[c] = f * (v0[c] + un[c] - uo[c]) + (1.0f - f) * un[c];
        vel[i] = out;
        grid_vel[s] = 0.5f * (un + uo);
      }
    }
  });
}

void advect_rk2(const SparseTopology& topo, double h, const FaceArrays& u_new, const FaceArrays& u_old,
                double dt, const ParticleBins& bins, std::span<const Vec3f> grid_vel, std::span<Vec3f> pos,
                bool threaded) {
  // A margin of 2 cells: the midpoint moves up to about a cell at CFL 2.
  using W = Window<2>;
  const float fdt = static_cast<float>(dt);
  const double inv = 1.0 / h;
  DECANT_CHECK(pos.size() == bins.order.size() && grid_vel.size() == pos.size(), "advect_rk2: expected ",
               bins.order.size(), " binned particles, got ", pos.size(), " positions, ", grid_vel.size(),
               " grid velocities");
  struct Buffers {
    float un[3][W::N], uo[3][W::N];
  };
  for_range(topo.num_blocks(), 1, threaded, [&](std::size_t b0, std::size_t b1) {
    auto win = std::make_unique<Buffers>();
    Stencil st;
    PointCoords pc;
    for (std::size_t b = b0; b < b1; ++b) {
      const auto [s0, s1] = block_particles(bins, b);
      if (s0 == s1) continue;
      for (std::size_t c = 0; c < 3; ++c) {
        load_window<2>(topo, b, u_new[c].data(), win->un[c]);
        load_window<2>(topo, b, u_old[c].data(), win->uo[c]);
      }
      const Int3 org = topo.origin(b);
      const int hint = static_cast<int>(b);
      int hb[3];
      hint_block(topo, hint, hb);
      for (uint32_t s = s0; s < s1; ++s) {
        const std::size_t i = bins.order[s];
        const Vec3f x{bins.sorted_pos[3 * s], bins.sorted_pos[3 * s + 1], bins.sorted_pos[3 * s + 2]};
        const Vec3f mid = x + (0.5f * fdt) * grid_vel[s];
        point_coords(mid, inv, pc);
        Vec3f v;
        for (int c = 0; c < 3; ++c) {  // the time-centred velocity (u_old + u_new) / 2 at mid
          float un, uo;
          int l0;
          float w[8];
          if (window_stencil<2>(pc, org, c, l0, w)) {
            un = 0;
            uo = 0;
            for (int k = 0; k < 8; ++k) {
              const int l = l0 + W::corner(k);
              un += w[k] * win->un[c][l];
              uo += w[k] * win->uo[c][l];
            }
          } else {
            stencil_of(topo, hint, hb, pc, c, st);
            apply_stencil2(st, u_new[static_cast<std::size_t>(c)], u_old[static_cast<std::size_t>(c)], un, uo);
          }
          v[c] = 0.5f * (un + uo);
        }
        pos[i] = x + fdt * v;
      }
    }
  });
}

namespace {

// The fused kernel's windows: for each component, the two fields a stage reads side by side
// ({u_new, u_old} for G2P, {u_new, u_old at the solid's velocity on boundary faces} for RK2's
// second stage), so that one 8-byte load fetches both values of a corner.
using FusedW = Window<2>;

// Both fields of one stage at a point, for the 3 components: un[c] = sum_k w_c[k] u_new(corner
// k), uo[c] likewise from the second field, each a sum over k = 0..7 in order, starting at
// +0, with w = (wx wy) wz: the floats of window_stencil and the scalar loops of
// grid_to_particles / advect_rk2. With SSE2 the 6 sums are lanes of two vectors (x and y
// components in one, z in the other), each lane its own sequential sum, so the order per
// sum is unchanged. Returns false if a corner lies outside the window (the caller then takes
// the general lookup). `cb` (may be null): any boundary face among the 8 corners, per corner 0.
inline bool gather_pairs(const PointCoords& pc, const Int3& org, const float* const win[3],
                         const uint8_t* const cb[3], float un[3], float uo[3], bool touched[3]) {
  using W = FusedW;
  const int o[3] = {org.x, org.y, org.z};
  int l0[3];
  for (int c = 0; c < 3; ++c) {
    int base[3];
    for (int ax = 0; ax < 3; ++ax) {
      base[ax] = (ax == c ? pc.bi[ax] : pc.bh[ax]) - o[ax];
      if (base[ax] < -2 || base[ax] > kBlockDim) return false;
    }
    l0[c] = W::index(base[0], base[1], base[2]);
  }
  if (cb != nullptr)
    for (int c = 0; c < 3; ++c) touched[c] = cb[c][l0[c]] != 0;
#if defined(__SSE2__)
  // Lanes of A: (x, u_new), (x, second), (y, u_new), (y, second); of B: (z, u_new), (z, second).
  const __m128 one = _mm_set1_ps(1.0f);
  const __m128 fxa = _mm_setr_ps(pc.fi[0], pc.fi[0], pc.fh[0], pc.fh[0]);
  const __m128 fya = _mm_setr_ps(pc.fh[1], pc.fh[1], pc.fi[1], pc.fi[1]);
  const __m128 fza = _mm_set1_ps(pc.fh[2]);
  const __m128 fxb = _mm_set1_ps(pc.fh[0]), fyb = _mm_set1_ps(pc.fh[1]), fzb = _mm_set1_ps(pc.fi[2]);
  const __m128 wxa[2] = {_mm_sub_ps(one, fxa), fxa}, wya[2] = {_mm_sub_ps(one, fya), fya},
               wza[2] = {_mm_sub_ps(one, fza), fza};
  const __m128 wxb[2] = {_mm_sub_ps(one, fxb), fxb}, wyb[2] = {_mm_sub_ps(one, fyb), fyb},
               wzb[2] = {_mm_sub_ps(one, fzb), fzb};
  const float* p0 = win[0] + 2 * l0[0];
  const float* p1 = win[1] + 2 * l0[1];
  const float* p2 = win[2] + 2 * l0[2];
  __m128 acc_a = _mm_setzero_ps(), acc_b = _mm_setzero_ps();
  const __m128 zero = _mm_setzero_ps();
  for (int k = 0; k < 8; ++k) {
    const int dx = k >> 2, dy = (k >> 1) & 1, dz = k & 1;
    const __m128 wa = _mm_mul_ps(_mm_mul_ps(wxa[dx], wya[dy]), wza[dz]);
    const __m128 wb = _mm_mul_ps(_mm_mul_ps(wxb[dx], wyb[dy]), wzb[dz]);
    const int off = 2 * W::corner(k);
    __m128 va = _mm_loadl_pi(zero, reinterpret_cast<const __m64*>(p0 + off));
    va = _mm_loadh_pi(va, reinterpret_cast<const __m64*>(p1 + off));
    const __m128 vb = _mm_loadl_pi(zero, reinterpret_cast<const __m64*>(p2 + off));
    acc_a = _mm_add_ps(acc_a, _mm_mul_ps(wa, va));
    acc_b = _mm_add_ps(acc_b, _mm_mul_ps(wb, vb));
  }
  alignas(16) float t[8];
  _mm_store_ps(t, acc_a);
  _mm_store_ps(t + 4, acc_b);
  un[0] = t[0];
  uo[0] = t[1];
  un[1] = t[2];
  uo[1] = t[3];
  un[2] = t[4];
  uo[2] = t[5];
#else
  for (int c = 0; c < 3; ++c) {
    float f[3];
    for (int ax = 0; ax < 3; ++ax) f[ax] = ax == c ? pc.fi[ax] : pc.fh[ax];
    const float wx[2] = {1.0f - f[0], f[0]}, wy[2] = {1.0f - f[1], f[1]}, wz[2] = {1.0f - f[2], f[2]};
    float a = 0, b = 0;
    for (int k = 0; k < 8; ++k) {
      const float w = wx[k >> 2] * wy[(k >> 1) & 1] * wz[k & 1];
      const float* p = win[c] + 2 * (l0[c] + W::corner(k));
      a += w * p[0];
      b += w * p[1];
    }
    un[c] = a;
    uo[c] = b;
  }
#endif
  return true;
}

// Interleaves two margin-2 windows into pairs.
inline void interleave(const float* a, const float* b, float* dst) {
  for (int l = 0; l < FusedW::N; ++l) {
    dst[2 * l] = a[l];
    dst[2 * l + 1] = b[l];
  }
}

}  // namespace

// The fused node: grid_to_particles' body and advect_rk2's, particle by particle, through
// one set of margin-2 windows (a particle's own corners lie in the margin-1 part, so its
// G2P stencil reads the same values as grid_to_particles' margin-1 window), each holding
// a component's two fields of a stage in pairs (gather_pairs); the second stage's pairs hold
// u_old with the boundary faces at the solid's velocity (what set_solid_faces wrote into
// u_old before advect_rk2), so u_old itself is not written; the boundary test of G2P is one
// byte per component (any boundary face among the 8 corners, precomputed per window).
// Before (dam break, 105k particles, 1 thread, callgrind): G2P 503M and advection 456M
// instructions over 7 steps, about 650 per particle each.
void grid_to_particles_advect(const SparseTopology& topo, double h, const ParticleBins& bins,
                              const FaceArrays& u_new, const FaceArrays& u_old, float flip, double dt,
                              const FaceFlags* boundary, const FaceArrays* u_solid, std::span<Vec3f> pos,
                              std::span<Vec3f> vel, std::span<Vec3f> previous_pos, bool threaded) {
  using W = FusedW;
  const std::size_t n = bins.order.size();
  DECANT_CHECK(pos.size() == n && vel.size() == n && (previous_pos.empty() || previous_pos.size() == n),
               "grid_to_particles_advect: expected ", n, " binned particles, got ", pos.size(), " positions, ",
               vel.size(), " velocities, ", previous_pos.size(), " previous positions");
  DECANT_CHECK((boundary == nullptr) == (u_solid == nullptr),
               "grid_to_particles_advect: expected the boundary flags and the solid's face velocities together");
  const float fdt = static_cast<float>(dt);
  const double inv = 1.0 / h;
  const bool solid = boundary != nullptr;
  struct Buffers {
    float un[W::N], uo[W::N], us[W::N];  // one component's windows, before interleaving
    uint8_t bd[W::N];
    alignas(16) float p[3][2 * W::N];  // {u_new, u_old}: G2P
    alignas(16) float q[3][2 * W::N];  // {u_new, u_old at u_solid on boundary faces}: RK2
    uint8_t cb[3][W::N];               // a boundary face among the 8 corners from here
  };
  for_range(topo.num_blocks(), 1, threaded, [&](std::size_t b0, std::size_t b1) {
    auto win = std::make_unique<Buffers>();
    Stencil st;
    PointCoords pc;
    const float* pw[3] = {win->p[0], win->p[1], win->p[2]};
    const float* qw[3] = {solid ? win->q[0] : win->p[0], solid ? win->q[1] : win->p[1],
                          solid ? win->q[2] : win->p[2]};
    const uint8_t* cbw[3] = {win->cb[0], win->cb[1], win->cb[2]};
    for (std::size_t b = b0; b < b1; ++b) {
      const auto [s0, s1] = block_particles(bins, b);
      if (s0 == s1) continue;
      for (std::size_t c = 0; c < 3; ++c) {
        load_window<2>(topo, b, u_new[c].data(), win->un);
        load_window<2>(topo, b, u_old[c].data(), win->uo);
        interleave(win->un, win->uo, win->p[c]);
        if (!solid) continue;
        load_window<2>(topo, b, (*boundary)[c].data(), win->bd);
        load_window<2>(topo, b, (*u_solid)[c].data(), win->us);
        for (int l = 0; l < W::N; ++l) win->us[l] = win->bd[l] ? win->us[l] : win->uo[l];
        interleave(win->un, win->us, win->q[c]);
        constexpr int kLast = W::N - W::corner(7);
        const uint8_t* d = win->bd;
        uint8_t* cb = win->cb[c];
        for (int l = 0; l < kLast; ++l)
          cb[l] = d[l] | d[l + W::corner(1)] | d[l + W::corner(2)] | d[l + W::corner(3)] | d[l + W::corner(4)] |
                  d[l + W::corner(5)] | d[l + W::corner(6)] | d[l + W::corner(7)];
        for (int l = kLast; l < W::N; ++l) cb[l] = 0;
      }
      const Int3 org = topo.origin(b);
      const int hint = static_cast<int>(b);
      int hb[3];
      hint_block(topo, hint, hb);
      for (uint32_t s = s0; s < s1; ++s) {
        const std::size_t i = bins.order[s];
        const Vec3f x{bins.sorted_pos[3 * s], bins.sorted_pos[3 * s + 1], bins.sorted_pos[3 * s + 2]};
        const Vec3f v0{bins.sorted_vel[3 * s], bins.sorted_vel[3 * s + 1], bins.sorted_vel[3 * s + 2]};
        // G2P, as grid_to_particles.
        point_coords(x, inv, pc);
        float un[3], uo[3];
        bool touched[3] = {false, false, false};
        if (!gather_pairs(pc, org, pw, solid ? cbw : nullptr, un, uo, touched))
          for (int c = 0; c < 3; ++c) {
            const std::size_t cc = static_cast<std::size_t>(c);
            stencil_of(topo, hint, hb, pc, c, st);
            apply_stencil2(st, u_new[cc], u_old[cc], un[c], uo[c]);
            if (solid)
              for (int k = 0; k < 8; ++k)
                if (st.id[k] >= 0 && (*boundary)[cc][static_cast<std::size_t>(st.id[k])]) touched[c] = true;
          }
        const float f = touched[0] || touched[1] || touched[2] ? 0.0f : flip;
        Vec3f out;
        for (int c = 0; c < 3; ++c) out[c] = f * (v0[c] + un[c] - uo[c]) + (1.0f - f) * un[c];
        vel[i] = out;
        // RK2, as advect_rk2, from the first stage just computed.
        const Vec3f gv = 0.5f * (Vec3f{un[0], un[1], un[2]} + Vec3f{uo[0], uo[1], uo[2]});
        const Vec3f mid = x + (0.5f * fdt) * gv;
        point_coords(mid, inv, pc);
        float a[3], bs[3];
        bool unused[3] = {false, false, false};
        if (!gather_pairs(pc, org, qw, nullptr, a, bs, unused))
          for (int c = 0; c < 3; ++c) {
            const std::size_t cc = static_cast<std::size_t>(c);
            stencil_of(topo, hint, hb, pc, c, st);
            a[c] = 0;
            bs[c] = 0;
            for (int k = 0; k < 8; ++k) {
              if (st.id[k] < 0) continue;
              const std::size_t id = static_cast<std::size_t>(st.id[k]);
              a[c] += st.w[k] * u_new[cc][id];
              bs[c] += st.w[k] * (solid && (*boundary)[cc][id] ? (*u_solid)[cc][id] : u_old[cc][id]);
            }
          }
        Vec3f v;
        for (int c = 0; c < 3; ++c) v[c] = 0.5f * (a[c] + bs[c]);
        if (!previous_pos.empty()) previous_pos[i] = x;
        pos[i] = x + fdt * v;
      }
    }
  });
}

// Two parallel passes over the blocks: (1) a cell is open if any of its 6 faces (its 3
// lower ones, stored with it, and the lower faces of its 3 upper neighbours) has a fraction
// > 0; (2) a closed face (fraction not > 0) is a boundary face if the cell above it (the
// one it is stored with) or the one below it is open. Each pass works on whole rows of a
// block (z runs, 8 contiguous values) with the neighbouring blocks' layers taken from the
// 6 side blocks, so the loops are branch-free and vectorize; the per-cell version it
// replaces (coordinates decoded and every neighbour looked up cell by cell; kept in
// tests/kernels/transfer_test.cpp as the reference, SolidBoundaryFaces.SameAsPerCellDefinition)
// took 1.56 ms on 1 thread and 0.86-1.14 ms on 2 (dam break, 105k particles).
void solid_boundary_faces(const SparseTopology& topo, const FaceArrays& fraction, FaceFlags& boundary,
                          bool threaded) {
  const std::size_t nb = topo.num_blocks(), nc = topo.num_cells();
  for (std::size_t ax = 0; ax < 3; ++ax)
    DECANT_CHECK(fraction[ax].size() == nc, "solid_boundary_faces: expected ", nc, " face fractions, got ",
                 fraction[ax].size());
  std::vector<uint8_t> open(nc);
  constexpr std::size_t stride[3] = {64, 8, 1};
  // The block next to k along axis at sign s (0: lower, 1: upper), or -1.
  auto side = [&](std::size_t k, std::size_t axis, int s) {
    int d[3] = {0, 0, 0};
    d[axis] = s ? 1 : -1;
    return topo.neighbour(k, d[0], d[1], d[2]);
  };
  for_range(nb, 4, threaded, [&](std::size_t b0, std::size_t b1) {
    for (std::size_t k = b0; k < b1; ++k) {
      const std::size_t base = k * kBlockVoxels;
      uint8_t* o = open.data() + base;
      const float* f[3] = {fraction[0].data() + base, fraction[1].data() + base, fraction[2].data() + base};
      for (int l = 0; l < kBlockVoxels; ++l)
        o[l] = static_cast<uint8_t>((f[0][l] > 0.0f) | (f[1][l] > 0.0f) | (f[2][l] > 0.0f));
      for (std::size_t ax = 0; ax < 3; ++ax) {
        const std::size_t st = stride[ax];
        const int up = side(k, ax, 1);
        const float* fu = up < 0 ? nullptr : fraction[ax].data() + static_cast<std::size_t>(up) * kBlockVoxels;
        // Runs of 8 st cells share the coordinates across ax: the first 7 st have their
        // upper neighbour st further in this block, the last st in the upper block.
        for (std::size_t r = 0; r < static_cast<std::size_t>(kBlockVoxels); r += 8 * st) {
          for (std::size_t l = r; l < r + 7 * st; ++l) o[l] |= f[ax][l + st] > 0.0f;
          if (fu)
            for (std::size_t l = r + 7 * st; l < r + 8 * st; ++l) o[l] |= fu[l - 7 * st] > 0.0f;
        }
      }
    }
  });
  for (std::size_t ax = 0; ax < 3; ++ax) boundary[ax].resize(nc);
  for_range(nb, 4, threaded, [&](std::size_t b0, std::size_t b1) {
    for (std::size_t k = b0; k < b1; ++k) {
      const std::size_t base = k * kBlockVoxels;
      const uint8_t* o = open.data() + base;
      for (std::size_t ax = 0; ax < 3; ++ax) {
        const std::size_t st = stride[ax];
        const int lo = side(k, ax, 0);
        const uint8_t* ol = lo < 0 ? nullptr : open.data() + static_cast<std::size_t>(lo) * kBlockVoxels;
        const float* f = fraction[ax].data() + base;
        uint8_t* bd = boundary[ax].data() + base;
        for (std::size_t r = 0; r < static_cast<std::size_t>(kBlockVoxels); r += 8 * st) {
          for (std::size_t l = r; l < r + st; ++l)
            bd[l] = static_cast<uint8_t>(!(f[l] > 0.0f) & ((o[l] | (ol ? ol[l + 7 * st] : uint8_t{0})) != 0));
          for (std::size_t l = r + st; l < r + 8 * st; ++l)
            bd[l] = static_cast<uint8_t>(!(f[l] > 0.0f) & ((o[l] | o[l - st]) != 0));
        }
      }
    }
  });
}

void set_solid_faces(const FaceFlags& boundary, const FaceArrays& u_solid, FaceArrays& u, bool threaded) {
  for (std::size_t a = 0; a < 3; ++a) {
    DECANT_CHECK(boundary[a].size() == u[a].size() && u_solid[a].size() == u[a].size(),
                 "set_solid_faces: expected arrays of ", u[a].size(), " faces, got boundary ", boundary[a].size(),
                 ", u_solid ", u_solid[a].size());
    for_range(u[a].size(), 1 << 14, threaded, [&](std::size_t b, std::size_t e) {
      for (std::size_t i = b; i < e; ++i)
        if (boundary[a][i]) u[a][i] = u_solid[a][i];
    });
  }
}

namespace {

// A cell of the 27-neighbourhood and the squared distance (in h^2) from the centre cell's
// centre to its nearest point: (number of non-zero offsets) / 4, less 1e-9 (see above).
struct NearCell {
  int d[3];
  double bound;
};
constexpr std::array<NearCell, 27> near_cells() {
  std::array<NearCell, 27> out{};
  int k = 0;
  for (int m = 0; m <= 3; ++m)
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz)
          if ((dx != 0) + (dy != 0) + (dz != 0) == m) out[static_cast<std::size_t>(k++)] = {{dx, dy, dz}, m * 0.25 * (1 - 1e-9)};
  return out;
}
constexpr std::array<NearCell, 27> kNearCells = near_cells();

}  // namespace

void liquid_level_set(const SparseTopology& topo, double h, const ParticleBins& bins, double radius,
                      std::vector<float>& phi, bool threaded) {
  phi.resize(topo.num_cells());
  const double h2 = h * h;
  const float fh = static_cast<float>(h);
  for_range(topo.num_blocks(), 2, threaded, [&](std::size_t b0, std::size_t b1) {
    auto halo = std::make_unique<Halo>();
    for (std::size_t b = b0; b < b1; ++b) {
      halo->load(topo, bins, b);
      const Int3 o = topo.origin(b);
      for (int l = 0; l < kBlockVoxels; ++l) {
        float& out = phi[b * kBlockVoxels + static_cast<std::size_t>(l)];
        // Inactive voxels lie outside the dilation (>= 1 voxel) of the particles' cells, so
        // no particle is in their 27-neighbourhood: +h, as below, without the look.
        if (!topo.active(b * kBlockVoxels + static_cast<std::size_t>(l))) {
          out = fh;
          continue;
        }
        const Int3 c = local_coord(l);
        int occupied = 0;
        for (int dx = -1; dx <= 1; ++dx)
          for (int dy = -1; dy <= 1; ++dy)
            for (int dz = -1; dz <= 1; ++dz) {
              const int k = Halo::index(c.x + dx, c.y + dy, c.z + dz);
              occupied += halo->end[k] > halo->begin[k] ? 1 : 0;
            }
        if (occupied == 27) {
          out = -fh;
          continue;
        }
        if (occupied == 0) {
          out = fh;
          continue;
        }
        const double cx = (o.x + c.x + 0.5) * h, cy = (o.y + c.y + 0.5) * h, cz = (o.z + c.z + 0.5) * h;
        double best2 = 1e30;
        // The 27 cells nearest first (own, 6 faces, 12 edges, 8 corners); a cell whose
        // nearest point is no closer than the best so far is skipped. The minimum does not
        // depend on the order, so the result is the same float as scanning all 27; the
        // bound is shrunk by 1e-9 for particles binned a rounding error outside their cell.
        // Measured: most liquid-side voxels stop after their own cell.
        for (const NearCell& nc : kNearCells) {
          if (best2 <= nc.bound * h2) break;
          const int k = Halo::index(c.x + nc.d[0], c.y + nc.d[1], c.z + nc.d[2]);
          for (uint32_t s = halo->begin[k]; s < halo->end[k]; ++s) {
            const double ex = bins.sorted_pos[3 * s] - cx, ey = bins.sorted_pos[3 * s + 1] - cy,
                         ez = bins.sorted_pos[3 * s + 2] - cz;
            best2 = std::min(best2, ex * ex + ey * ey + ez * ez);
          }
        }
        out = static_cast<float>(std::min(std::sqrt(best2) - radius, h));
      }
    }
  });
}

double liquid_volume(const SparseTopology& topo, double h, std::span<const float> phi) {
  double sum = 0;
  for (std::size_t c = 0; c < topo.num_cells(); ++c)
    if (topo.active(c)) sum += std::clamp(0.5 - phi[c] / h, 0.0, 1.0);
  return sum * h * h * h;
}

}  // namespace decant::kernels
