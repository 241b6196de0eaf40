#include "kernels/transfer.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

#include "kernels/error.h"

namespace decant::kernels {
namespace {

template <class F>
void for_range(std::size_t n, std::size_t grain, bool threaded, F&& f) {
  if (threaded && n > grain)
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, grain),
                      [&](const tbb::blocked_range<std::size_t>& r) { f(r.begin(), r.end()); });
  else
    f(std::size_t{0}, n);
}

inline int ifloor(double v) { return static_cast<int>(std::floor(v)); }
// Block offset (-1, 0, 1) of a halo coordinate h in [-1, 8] relative to a block.
inline int halo_block(int h) { return h < 0 ? -1 : (h >= kBlockDim ? 1 : 0); }

// Staggered offsets: component a lives at integer index along a, half-integer elsewhere.
inline double face_offset(int comp, int axis) { return comp == axis ? 0.0 : 0.5; }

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
  const std::size_t n = pos.size();
  const double inv = 1.0 / h;
  bins.block.resize(n);
  bins.cell.resize(n);
  for_range(n, 4096, threaded, [&](std::size_t a, std::size_t b) {
    int last = -1;
    for (std::size_t i = a; i < b; ++i) {
      const Int3 c{ifloor(pos[i].x * inv), ifloor(pos[i].y * inv), ifloor(pos[i].z * inv)};
      const long id = topo.cell_index(c, last);
      DECANT_CHECK(id >= 0, "bin_particles: particle ", i, " at (", pos[i].x, ", ", pos[i].y, ", ",
                   pos[i].z, ") lies in no allocated block");
      last = static_cast<int>(id / kBlockVoxels);
      bins.block[i] = last;
      bins.cell[i] = static_cast<uint32_t>(id);
    }
  });
  // Counting sort, serial: a histogram and a scan over the cells, then a stable scatter
  // (about 1 ms for 105k particles; deterministic by construction).
  const std::size_t nc = topo.num_cells();
  bins.cell_start.assign(nc + 1, 0);
  for (std::size_t i = 0; i < n; ++i) ++bins.cell_start[bins.cell[i] + 1];
  for (std::size_t c = 0; c < nc; ++c) bins.cell_start[c + 1] += bins.cell_start[c];
  bins.order.resize(n);
  {
    std::vector<uint32_t> cursor(bins.cell_start.begin(), bins.cell_start.end() - 1);
    for (std::size_t i = 0; i < n; ++i) bins.order[cursor[bins.cell[i]]++] = static_cast<uint32_t>(i);
  }
  bins.sorted_pos.resize(3 * n);
  bins.sorted_vel.resize(3 * n);
  for_range(n, 4096, threaded, [&](std::size_t a, std::size_t b) {
    for (std::size_t s = a; s < b; ++s) {
      const uint32_t i = bins.order[s];
      bins.sorted_pos[3 * s] = pos[i].x;
      bins.sorted_pos[3 * s + 1] = pos[i].y;
      bins.sorted_pos[3 * s + 2] = pos[i].z;
      bins.sorted_vel[3 * s] = vel[i].x;
      bins.sorted_vel[3 * s + 1] = vel[i].y;
      bins.sorted_vel[3 * s + 2] = vel[i].z;
    }
  });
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

void particles_to_grid(const SparseTopology& topo, double h, const ParticleBins& bins,
                       FaceArrays& u, FaceArrays& weight, bool threaded) {
  const std::size_t nc = topo.num_cells();
  for (int a = 0; a < 3; ++a) {
    u[a].resize(nc);
    weight[a].resize(nc);
  }
  const double inv = 1.0 / h;
  for_range(topo.num_blocks(), 2, threaded, [&](std::size_t b0, std::size_t b1) {
    std::vector<float> num(3 * kBlockVoxels), den(3 * kBlockVoxels);
    auto halo = std::make_unique<Halo>();
    for (std::size_t b = b0; b < b1; ++b) {
      std::fill(num.begin(), num.end(), 0.0f);
      std::fill(den.begin(), den.end(), 0.0f);
      halo->load(topo, bins, b);
      const Int3 o = topo.origin(b);
      for (int k = 0; k < 1000; ++k) {
        for (uint32_t s = halo->begin[k]; s < halo->end[k]; ++s) {
          const float* p = &bins.sorted_pos[3 * s];
          const float* v = &bins.sorted_vel[3 * s];
          for (int a = 0; a < 3; ++a) {
            double g[3];
            int base[3];
            float f[3];
            bool any = true;
            for (int ax = 0; ax < 3; ++ax) {
              g[ax] = p[ax] * inv - face_offset(a, ax) - (ax == 0 ? o.x : ax == 1 ? o.y : o.z);
              base[ax] = ifloor(g[ax]);
              f[ax] = static_cast<float>(g[ax] - base[ax]);
              if (base[ax] < -1 || base[ax] > kBlockDim - 1) any = false;
            }
            if (!any) continue;
            for (int dx = 0; dx < 2; ++dx) {
              const int ix = base[0] + dx;
              if (ix < 0 || ix >= kBlockDim) continue;
              const float wx = dx ? f[0] : 1.0f - f[0];
              for (int dy = 0; dy < 2; ++dy) {
                const int iy = base[1] + dy;
                if (iy < 0 || iy >= kBlockDim) continue;
                const float wxy = wx * (dy ? f[1] : 1.0f - f[1]);
                for (int dz = 0; dz < 2; ++dz) {
                  const int iz = base[2] + dz;
                  if (iz < 0 || iz >= kBlockDim) continue;
                  const float w = wxy * (dz ? f[2] : 1.0f - f[2]);
                  const int l = a * kBlockVoxels + local_index(ix, iy, iz);
                  num[l] += w * v[a];
                  den[l] += w;
                }
              }
            }
          }
        }
      }
      for (int a = 0; a < 3; ++a)
        for (int l = 0; l < kBlockVoxels; ++l) {
          const float d = den[a * kBlockVoxels + l];
          u[a][b * kBlockVoxels + l] = d > 0 ? num[a * kBlockVoxels + l] / d : 0.0f;
          weight[a][b * kBlockVoxels + l] = d;
        }
    }
  });
}

namespace {

// Indices and trilinear weights of the 8 faces around x for component a. Blocks are
// resolved through the hint block's 27-neighbour table (a table read per corner), with
// the hash lookup only when x is more than a block away from the hint.
struct Stencil {
  long id[8];
  double w[8];
};

inline void stencil(const SparseTopology& topo, double inv_h, int a, const Vec3f& x, int hint, Stencil& st) {
  int lo[3][2], off[3][2];
  double f[3];
  Int3 hb{0, 0, 0};
  if (hint >= 0) {
    const Int3 o = topo.origin(static_cast<std::size_t>(hint));
    hb = {o.x >> kBlockLog2, o.y >> kBlockLog2, o.z >> kBlockLog2};
  }
  const int hbc[3] = {hb.x, hb.y, hb.z};
  bool near = hint >= 0;
  for (int ax = 0; ax < 3; ++ax) {
    const double g = x[ax] * inv_h - face_offset(a, ax);
    const int base = ifloor(g);
    f[ax] = g - base;
    for (int d = 0; d < 2; ++d) {
      const int c = base + d;
      lo[ax][d] = c;
      off[ax][d] = block_of(c) - hbc[ax];
      if (off[ax][d] < -1 || off[ax][d] > 1) near = false;
    }
  }
  int k = 0;
  for (int dx = 0; dx < 2; ++dx)
    for (int dy = 0; dy < 2; ++dy)
      for (int dz = 0; dz < 2; ++dz, ++k) {
        st.w[k] = (dx ? f[0] : 1 - f[0]) * (dy ? f[1] : 1 - f[1]) * (dz ? f[2] : 1 - f[2]);
        int b;
        if (near)
          b = topo.neighbour(static_cast<std::size_t>(hint), off[0][dx], off[1][dy], off[2][dz]);
        else
          b = topo.find_block({block_of(lo[0][dx]), block_of(lo[1][dy]), block_of(lo[2][dz])});
        st.id[k] = b < 0 ? -1 : static_cast<long>(b) * kBlockVoxels + local_index(lo[0][dx], lo[1][dy], lo[2][dz]);
      }
}

inline double apply_stencil(const Stencil& st, const std::vector<float>& u) {
  double acc = 0;
  for (int k = 0; k < 8; ++k)
    if (st.id[k] >= 0) acc += st.w[k] * u[static_cast<std::size_t>(st.id[k])];
  return acc;
}

}  // namespace

Vec3f sample_faces(const SparseTopology& topo, double h, const FaceArrays& u, Vec3f x, int hint) {
  const double inv = 1.0 / h;
  Vec3f out;
  Stencil st;
  for (int a = 0; a < 3; ++a) {
    stencil(topo, inv, a, x, hint, st);
    out[a] = static_cast<float>(apply_stencil(st, u[static_cast<std::size_t>(a)]));
  }
  return out;
}

void grid_to_particles(const SparseTopology& topo, double h, const ParticleBins& bins,
                       const FaceArrays& u_new, const FaceArrays& u_old, float flip,
                       std::span<const Vec3f> pos, std::span<Vec3f> vel, std::span<Vec3f> grid_vel,
                       bool threaded) {
  for_range(pos.size(), 2048, threaded, [&](std::size_t a, std::size_t b) {
    const double inv = 1.0 / h;
    Stencil st;
    for (std::size_t i = a; i < b; ++i) {
      Vec3f un, uo;
      for (int c = 0; c < 3; ++c) {  // one stencil, two fields
        stencil(topo, inv, c, pos[i], bins.block[i], st);
        un[c] = static_cast<float>(apply_stencil(st, u_new[static_cast<std::size_t>(c)]));
        uo[c] = static_cast<float>(apply_stencil(st, u_old[static_cast<std::size_t>(c)]));
      }
      vel[i] = flip * (vel[i] + un - uo) + (1.0f - flip) * un;
      grid_vel[i] = 0.5f * (un + uo);
    }
  });
}

void advect_rk2(const SparseTopology& topo, double h, const FaceArrays& u_new, const FaceArrays& u_old,
                double dt, const ParticleBins& bins, std::span<const Vec3f> grid_vel, std::span<Vec3f> pos,
                bool threaded) {
  const float fdt = static_cast<float>(dt);
  const double inv = 1.0 / h;
  for_range(pos.size(), 2048, threaded, [&](std::size_t a, std::size_t b) {
    Stencil st;
    for (std::size_t i = a; i < b; ++i) {
      const Vec3f mid = pos[i] + (0.5f * fdt) * grid_vel[i];
      Vec3f v;
      for (int c = 0; c < 3; ++c) {  // the time-centred velocity (u_old + u_new) / 2 at mid
        stencil(topo, inv, c, mid, bins.block[i], st);
        v[c] = static_cast<float>(0.5 * (apply_stencil(st, u_new[static_cast<std::size_t>(c)]) +
                                         apply_stencil(st, u_old[static_cast<std::size_t>(c)])));
      }
      pos[i] = pos[i] + fdt * v;
    }
  });
}

void liquid_level_set(const SparseTopology& topo, double h, const ParticleBins& bins, double radius,
                      std::vector<float>& phi, bool threaded) {
  phi.resize(topo.num_cells());
  const float fh = static_cast<float>(h);
  for_range(topo.num_blocks(), 2, threaded, [&](std::size_t b0, std::size_t b1) {
    auto halo = std::make_unique<Halo>();
    for (std::size_t b = b0; b < b1; ++b) {
      halo->load(topo, bins, b);
      const Int3 o = topo.origin(b);
      for (int l = 0; l < kBlockVoxels; ++l) {
        const Int3 c = local_coord(l);
        int occupied = 0;
        for (int dx = -1; dx <= 1; ++dx)
          for (int dy = -1; dy <= 1; ++dy)
            for (int dz = -1; dz <= 1; ++dz) {
              const int k = Halo::index(c.x + dx, c.y + dy, c.z + dz);
              occupied += halo->end[k] > halo->begin[k] ? 1 : 0;
            }
        float& out = phi[b * kBlockVoxels + static_cast<std::size_t>(l)];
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
        for (int dx = -1; dx <= 1; ++dx)
          for (int dy = -1; dy <= 1; ++dy)
            for (int dz = -1; dz <= 1; ++dz) {
              const int k = Halo::index(c.x + dx, c.y + dy, c.z + dz);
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
