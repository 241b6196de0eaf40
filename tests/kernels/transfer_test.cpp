#include "kernels/transfer.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <random>

#include "kernels/seed.h"
#include "kernels/level_set.h"

using namespace decant::kernels;

namespace {

struct Blob {
  double h = 0.1;
  std::vector<Vec3f> pos, vel;
  SparseTopology topo;
  ParticleBins bins;
  void build(int dilation = 2) {
    std::vector<Int3> cells;
    particle_cells(h, pos, cells);
    topo.rebuild(cells, dilation);
    bin_particles(topo, h, pos, vel, bins);
  }
};

Blob random_blob(std::size_t n, unsigned seed) {
  Blob s;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-0.37f, 0.93f);  // crosses block boundaries and 0
  for (std::size_t i = 0; i < n; ++i) {
    s.pos.push_back({u(rng), u(rng), u(rng)});
    s.vel.push_back({u(rng), u(rng), u(rng)});
  }
  s.build();
  return s;
}

}  // namespace

// The counting sort is stable: cells ascend, and inside a cell original indices ascend.
TEST(Bins, StableSortByCell) {
  Blob s = random_blob(40000, 1);  // more than two chunks of 16384
  ASSERT_EQ(s.bins.order.size(), s.pos.size());
  for (std::size_t k = 1; k < s.bins.order.size(); ++k) {
    const uint32_t a = s.bins.order[k - 1], b = s.bins.order[k];
    ASSERT_TRUE(s.bins.cell[a] < s.bins.cell[b] || (s.bins.cell[a] == s.bins.cell[b] && a < b));
  }
  for (std::size_t i = 0; i < s.pos.size(); ++i) {
    const uint32_t c = s.bins.cell[i];
    EXPECT_LE(s.bins.cell_start[c], s.bins.cell_start[c + 1]);
  }
  // Every cell's range holds exactly its particles, and serial binning gives the same arrays.
  ASSERT_EQ(s.bins.cell_start.size(), s.topo.num_cells() + 1);
  ASSERT_EQ(s.bins.cell_start.back(), s.pos.size());
  for (std::size_t c = 0; c < s.topo.num_cells(); ++c)
    for (uint32_t k = s.bins.cell_start[c]; k < s.bins.cell_start[c + 1]; ++k) ASSERT_EQ(s.bins.cell[s.bins.order[k]], c);
  ParticleBins serial;
  bin_particles(s.topo, s.h, s.pos, s.vel, serial, false);
  EXPECT_EQ(serial.order, s.bins.order);
  EXPECT_EQ(serial.cell_start, s.bins.cell_start);
  EXPECT_EQ(serial.sorted_pos, s.bins.sorted_pos);
}

TEST(Topology, DilationOfOneCell) {
  SparseTopology t;
  std::vector<Int3> cells{{1, 1, 1}};
  t.rebuild(cells, 3);
  EXPECT_EQ(t.active_voxels(), 7u * 7u * 7u);  // a 26-neighbour dilation by 3: a 7^3 cube
  EXPECT_EQ(t.num_blocks(), 8u);               // [-2,4]^3 crosses x, y, z = 0: 2 x 2 x 2 blocks
  const int b = t.find_block({0, 0, 0});
  ASSERT_GE(b, 0);
  EXPECT_EQ(t.neighbour(static_cast<std::size_t>(b), -1, -1, -1), t.find_block({-1, -1, -1}));
  EXPECT_EQ(t.neighbour(static_cast<std::size_t>(b), 1, 0, 0), -1);
}

// Each particle's 8 weights per component sum to 1, so the face weights sum to the
// particle count (float sums of ~1e4 terms: relative 1e-4).
TEST(ParticlesToGrid, WeightsPartitionUnity) {
  Blob s = random_blob(20000, 2);
  FaceArrays u, w;
  particles_to_grid(s.topo, s.h, s.bins, u, w);
  for (int a = 0; a < 3; ++a) {
    double sum = 0;
    for (float x : w[static_cast<std::size_t>(a)]) sum += x;
    EXPECT_NEAR(sum, 20000.0, 20000.0 * 1e-4);
  }
}

// P2G against its definition, summed in double per face over every particle's 8
// trilinear corners (looked up one by one): u = sum(w v) / sum(w) and weight = sum(w).
// Float sums of at most ~60 terms of size <= 1 in another order: 2e-6 absolute. And the
// same floats serially and threaded (the colour order fixes each face's summation).
TEST(ParticlesToGrid, MatchesPerParticleDefinitionAndIsThreadIndependent) {
  Blob s = random_blob(20000, 15);
  FaceArrays u, w, u1, w1;
  particles_to_grid(s.topo, s.h, s.bins, u, w, true);
  particles_to_grid(s.topo, s.h, s.bins, u1, w1, false);
  for (std::size_t a = 0; a < 3; ++a) {
    ASSERT_EQ(u[a], u1[a]);
    ASSERT_EQ(w[a], w1[a]);
  }
  std::array<std::vector<double>, 3> num, den;
  for (std::size_t a = 0; a < 3; ++a) {
    num[a].assign(s.topo.num_cells(), 0.0);
    den[a].assign(s.topo.num_cells(), 0.0);
  }
  for (std::size_t i = 0; i < s.pos.size(); ++i)
    for (int c = 0; c < 3; ++c) {
      int base[3];
      double f[3];
      for (int ax = 0; ax < 3; ++ax) {
        const double g = s.pos[i][ax] / s.h - (ax == c ? 0.0 : 0.5);
        base[ax] = static_cast<int>(std::floor(g));
        f[ax] = g - base[ax];
      }
      for (int k = 0; k < 8; ++k) {
        const int d[3] = {k >> 2, (k >> 1) & 1, k & 1};
        const long id = s.topo.cell_index({base[0] + d[0], base[1] + d[1], base[2] + d[2]}, -1);
        if (id < 0) continue;
        double wt = 1;
        for (int ax = 0; ax < 3; ++ax) wt *= d[ax] ? f[ax] : 1 - f[ax];
        num[static_cast<std::size_t>(c)][static_cast<std::size_t>(id)] += wt * s.vel[i][c];
        den[static_cast<std::size_t>(c)][static_cast<std::size_t>(id)] += wt;
      }
    }
  std::size_t faces = 0;
  for (std::size_t a = 0; a < 3; ++a)
    for (std::size_t id = 0; id < s.topo.num_cells(); ++id) {
      ASSERT_NEAR(w[a][id], den[a][id], 2e-6 * std::max(1.0, den[a][id])) << "component " << a << " face " << id;
      if (den[a][id] > 1e-3) {
        ++faces;
        ASSERT_NEAR(u[a][id], num[a][id] / den[a][id], 2e-5) << "component " << a << " face " << id;
      }
    }
  EXPECT_GT(faces, 10000u);
}

// The two-pass P2G (each block's window, then each block gathering the windows that cover
// it in colour order) gives the same floats as the 8-phase version it replaced: colour by
// colour (parity of the block coordinates), each block's window (its particles in bin
// order) added into the arrays, then divided. Written out here as that reference.
TEST(ParticlesToGrid, SameSumsAsColourPhases) {
  Blob s = random_blob(30000, 21);
  P2GWorkspace ws;
  FaceArrays u, w;
  particles_to_grid(s.topo, s.h, s.bins, u, w, true, &ws);
  std::array<std::vector<float>, 3> num, den;
  for (std::size_t a = 0; a < 3; ++a) {
    num[a].assign(s.topo.num_cells(), 0.0f);
    den[a].assign(s.topo.num_cells(), 0.0f);
  }
  const double inv = 1.0 / s.h;
  auto widx = [](int x, int y, int z) { return ((x + 1) * 10 + (y + 1)) * 10 + (z + 1); };
  for (int colour = 0; colour < 8; ++colour)
    for (std::size_t b = 0; b < s.topo.num_blocks(); ++b) {
      const Int3 o = s.topo.origin(b);
      if ((((o.x >> 3) & 1) << 2 | ((o.y >> 3) & 1) << 1 | ((o.z >> 3) & 1)) != colour) continue;
      const uint32_t s0 = s.bins.cell_start[b * 512], s1 = s.bins.cell_start[(b + 1) * 512];
      if (s0 == s1) continue;
      std::vector<float> wn(3000, 0.0f), wd(3000, 0.0f);
      const double org[3] = {double(o.x), double(o.y), double(o.z)};
      for (uint32_t k = s0; k < s1; ++k) {
        const float* p = &s.bins.sorted_pos[3 * k];
        const float* v = &s.bins.sorted_vel[3 * k];
        int bi[3], bh[3];
        float fi[3], fh[3];
        for (int ax = 0; ax < 3; ++ax) {
          const double g = p[ax] * inv - org[ax];
          const double fl = std::floor(g), flh = std::floor(g - 0.5);
          bi[ax] = static_cast<int>(fl);
          fi[ax] = static_cast<float>(g - fl);
          bh[ax] = static_cast<int>(flh);
          fh[ax] = static_cast<float>(g - 0.5 - flh);
        }
        for (int a = 0; a < 3; ++a) {
          int base[3];
          float f[3];
          for (int ax = 0; ax < 3; ++ax) {
            base[ax] = std::clamp(ax == a ? bi[ax] : bh[ax], -1, 7);
            f[ax] = ax == a ? fi[ax] : fh[ax];
          }
          const float wx[2] = {1.0f - f[0], f[0]}, wy[2] = {1.0f - f[1], f[1]}, wz[2] = {1.0f - f[2], f[2]};
          for (int c = 0; c < 8; ++c) {
            const int l = 1000 * a + widx(base[0] + (c >> 2), base[1] + ((c >> 1) & 1), base[2] + (c & 1));
            const float wt = wx[c >> 2] * wy[(c >> 1) & 1] * wz[c & 1];
            wn[static_cast<std::size_t>(l)] += wt * v[a];
            wd[static_cast<std::size_t>(l)] += wt;
          }
        }
      }
      for (int a = 0; a < 3; ++a)
        for (int x = -1; x <= 8; ++x)
          for (int y = -1; y <= 8; ++y)
            for (int z = -1; z <= 8; ++z) {
              const long id = s.topo.cell_index({o.x + x, o.y + y, o.z + z}, -1);
              if (id < 0) continue;
              const std::size_t l = static_cast<std::size_t>(1000 * a + widx(x, y, z));
              num[static_cast<std::size_t>(a)][static_cast<std::size_t>(id)] += wn[l];
              den[static_cast<std::size_t>(a)][static_cast<std::size_t>(id)] += wd[l];
            }
    }
  std::size_t nonzero = 0;
  for (std::size_t a = 0; a < 3; ++a)
    for (std::size_t id = 0; id < s.topo.num_cells(); ++id) {
      const float d = den[a][id];
      const float ref = d > 0 ? num[a][id] / d : 0.0f;
      ASSERT_EQ(w[a][id], d) << "component " << a << " face " << id;
      ASSERT_EQ(u[a][id], ref) << "component " << a << " face " << id;
      nonzero += d > 0 ? 1 : 0;
    }
  EXPECT_GT(nonzero, 8000u);
  // A second call through the same workspace (now sized) gives the same floats.
  FaceArrays u2, w2;
  particles_to_grid(s.topo, s.h, s.bins, u2, w2, false, &ws);
  for (std::size_t a = 0; a < 3; ++a) {
    ASSERT_EQ(u2[a], u[a]);
    ASSERT_EQ(w2[a], w[a]);
  }
}

// A uniform velocity transfers exactly (a weighted mean of equal values), and G2P of it
// gives it back, for PIC and FLIP alike (float: 1e-6 relative).
TEST(ParticlesToGrid, UniformFieldRoundTrip) {
  Blob s = random_blob(8000, 3);
  for (auto& v : s.vel) v = {0.3f, -1.2f, 2.5f};
  s.build();
  FaceArrays u, w;
  particles_to_grid(s.topo, s.h, s.bins, u, w);
  for (int a = 0; a < 3; ++a)
    for (std::size_t i = 0; i < u[static_cast<std::size_t>(a)].size(); ++i)
      if (w[static_cast<std::size_t>(a)][i] > 0) {
        ASSERT_NEAR(u[static_cast<std::size_t>(a)][i], s.vel[0][a], 3e-6);
      }
  std::vector<Vec3f> v = s.vel, gv(v.size());
  FaceArrays u_new = u;
  u_new[2] = u[2];
  for (auto& x : u_new[2]) x -= 0.5f;  // a grid change of -0.5 in z
  grid_to_particles(s.topo, s.h, s.bins, u_new, u, 0.0f, s.pos, v, gv);
  for (const Vec3f& x : v) {
    ASSERT_NEAR(x.x, 0.3f, 3e-6);
    ASSERT_NEAR(x.z, 2.0f, 3e-6);  // FLIP: 2.5 + (-0.5)
  }
}

// Trilinear interpolation of the staggered grid is exact for a linear field
// (float values, 1e-5 absolute for |u| <= 3).
TEST(SampleFaces, ExactForLinearFields) {
  Blob s = random_blob(2000, 4);
  FaceArrays u;
  for (int a = 0; a < 3; ++a) u[static_cast<std::size_t>(a)].assign(s.topo.num_cells(), 0.0f);
  auto field = [](int a, double x, double y, double z) { return a == 0 ? 1 + x - 2 * y : (a == 1 ? 0.5 * z : x + y + z); };
  for (std::size_t b = 0; b < s.topo.num_blocks(); ++b)
    for (int l = 0; l < kBlockVoxels; ++l) {
      const Int3 o = s.topo.origin(b), c = local_coord(l);
      for (int a = 0; a < 3; ++a) {
        double p[3] = {(o.x + c.x + 0.5) * s.h, (o.y + c.y + 0.5) * s.h, (o.z + c.z + 0.5) * s.h};
        p[a] -= 0.5 * s.h;
        u[static_cast<std::size_t>(a)][b * kBlockVoxels + static_cast<std::size_t>(l)] = static_cast<float>(field(a, p[0], p[1], p[2]));
      }
    }
  for (std::size_t i = 0; i < s.pos.size(); i += 7) {
    const Vec3f x = s.pos[i];
    const Vec3f v = sample_faces(s.topo, s.h, u, x, s.bins.block[i]);
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(v[a], field(a, x.x, x.y, x.z), 1e-5);
  }
}

// Advection of a uniform field: x += dt u exactly (float: 1e-6 m).
TEST(Advect, UniformTranslation) {
  Blob s = random_blob(1000, 5);
  FaceArrays u;
  for (int a = 0; a < 3; ++a) u[static_cast<std::size_t>(a)].assign(s.topo.num_cells(), a == 0 ? 1.0f : 0.0f);
  std::vector<Vec3f> gv(s.pos.size(), Vec3f{1, 0, 0});
  std::vector<Vec3f> p = s.pos;
  advect_rk2(s.topo, s.h, u, u, 0.05, s.bins, gv, p);
  for (std::size_t i = 0; i < p.size(); ++i) {
    EXPECT_NEAR(p[i].x, s.pos[i].x + 0.05f, 1e-6);
    EXPECT_EQ(p[i].y, s.pos[i].y);
  }
}

// Random face fields on a blob's topology (values in [-1, 1], boundary flags on ~10%).
static FaceArrays random_faces(const Blob& s, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  FaceArrays f;
  for (auto& a : f) {
    a.resize(s.topo.num_cells());
    for (float& x : a) x = u(rng);
  }
  return f;
}

// The windowed G2P (each block's faces copied once) against the per-point reference:
// sample_faces without a hint (every corner looked up in the block hash) and the
// boundary flags of the 8 corners found the same way. Bitwise: the same products summed
// in the same order (a missing block's faces read 0, adding +0). PIC where a corner is a
// boundary face of its component.
TEST(GridToParticles, BitwiseEqualToPerPointSampling) {
  Blob s = random_blob(20000, 6);
  const FaceArrays un = random_faces(s, 7), uo = random_faces(s, 8);
  FaceFlags bd;
  std::mt19937 rng(9);
  for (auto& a : bd) {
    a.resize(s.topo.num_cells());
    for (auto& x : a) x = (rng() % 10) == 0 ? 1 : 0;
  }
  const float flip = 0.95f;
  for (const FaceFlags* boundary : std::array<const FaceFlags*, 2>{nullptr, &bd}) {
    std::vector<Vec3f> v = s.vel, gv(v.size());
    grid_to_particles(s.topo, s.h, s.bins, un, uo, flip, s.pos, v, gv, true, boundary);
    for (std::size_t i = 0; i < s.pos.size(); ++i) {
      const Vec3f x = s.pos[i];
      const Vec3f a = sample_faces(s.topo, s.h, un, x, -1), b = sample_faces(s.topo, s.h, uo, x, -1);
      float f = flip;
      if (boundary != nullptr)
        for (int c = 0; c < 3; ++c) {
          int base[3];
          for (int ax = 0; ax < 3; ++ax) {
            const double g = x[ax] / s.h;
            base[ax] = static_cast<int>(std::floor(ax == c ? g : g - 0.5));
          }
          for (int k = 0; k < 8; ++k) {
            const long id = s.topo.cell_index({base[0] + (k >> 2), base[1] + ((k >> 1) & 1), base[2] + (k & 1)}, -1);
            if (id >= 0 && bd[static_cast<std::size_t>(c)][static_cast<std::size_t>(id)]) f = 0.0f;
          }
        }
      for (int c = 0; c < 3; ++c) {
        const float want = f * (s.vel[i][c] + a[c] - b[c]) + (1.0f - f) * a[c];
        ASSERT_EQ(v[i][c], want) << "particle " << i << " component " << c;
      }
    }
    for (std::size_t k = 0; k < s.pos.size(); ++k) {  // grid_vel is in bin order
      const std::size_t i = s.bins.order[k];
      const Vec3f a = sample_faces(s.topo, s.h, un, s.pos[i], -1), b = sample_faces(s.topo, s.h, uo, s.pos[i], -1);
      ASSERT_EQ(gv[k], 0.5f * (a + b)) << "particle " << i;
    }
  }
}

// The windowed RK2 against per-point sampling, bitwise, with steps long enough that many
// midpoints leave the block's window (the general lookup then serves them).
TEST(Advect, BitwiseEqualToPerPointSampling) {
  Blob s = random_blob(20000, 10);
  const FaceArrays un = random_faces(s, 11), uo = random_faces(s, 12);
  for (double dt : {0.05, 0.4}) {
    std::vector<Vec3f> gv(s.pos.size());
    std::mt19937 rng(13);
    std::uniform_real_distribution<float> u(-1.0f, 1.0f);
    for (Vec3f& g : gv) g = {u(rng), u(rng), u(rng)};
    std::vector<Vec3f> p = s.pos;
    advect_rk2(s.topo, s.h, un, uo, dt, s.bins, gv, p);
    const float fdt = static_cast<float>(dt);
    for (std::size_t k = 0; k < p.size(); ++k) {
      const std::size_t i = s.bins.order[k];  // grid_vel is in bin order
      const Vec3f mid = s.pos[i] + (0.5f * fdt) * gv[k];
      const Vec3f a = sample_faces(s.topo, s.h, un, mid, -1), b = sample_faces(s.topo, s.h, uo, mid, -1);
      Vec3f w;
      for (int c = 0; c < 3; ++c) w[c] = 0.5f * (a[c] + b[c]);
      ASSERT_EQ(p[i], s.pos[i] + fdt * w) << "particle " << i << " dt " << dt;
    }
  }
}

// The engine's fused node against the three kernels it replaces, run one after the other:
// grid_to_particles (with the boundary flags), set_solid_faces on a copy of u_old, then
// advect_rk2. Bitwise (the same products summed in the same order), on 1 and 2 threads,
// without solids and with 1 face in 10 a boundary face, and with a step long enough that
// many midpoints leave the margin-2 window (the general lookup then serves them).
TEST(GridToParticlesAdvect, BitwiseEqualToTheSeparateKernels) {
  Blob s = random_blob(20000, 14);
  const FaceArrays un = random_faces(s, 15), uo = random_faces(s, 16), us = random_faces(s, 17);
  FaceFlags bd;
  std::mt19937 rng(18);
  for (auto& a : bd) {
    a.resize(s.topo.num_cells());
    for (auto& x : a) x = (rng() % 10) == 0 ? 1 : 0;
  }
  const float flip = 0.95f;
  for (int threads : {1, 2}) {
    tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(threads));
    for (bool solid : {false, true})
      for (double dt : {0.05, 0.4}) {
        const FaceFlags* boundary = solid ? &bd : nullptr;
        std::vector<Vec3f> v_ref = s.vel, gv(s.pos.size()), p_ref = s.pos;
        grid_to_particles(s.topo, s.h, s.bins, un, uo, flip, s.pos, v_ref, gv, true, boundary);
        FaceArrays uo_solid = uo;
        if (solid) set_solid_faces(bd, us, uo_solid);
        advect_rk2(s.topo, s.h, un, uo_solid, dt, s.bins, gv, p_ref);

        std::vector<Vec3f> v = s.vel, p = s.pos, prev(s.pos.size());
        grid_to_particles_advect(s.topo, s.h, s.bins, un, uo, flip, dt, boundary, solid ? &us : nullptr, p, v, prev);
        std::size_t moved_out = 0;
        for (std::size_t i = 0; i < s.pos.size(); ++i) {
          ASSERT_EQ(v[i], v_ref[i]) << "particle " << i << " threads " << threads << " solid " << solid;
          ASSERT_EQ(p[i], p_ref[i]) << "particle " << i << " threads " << threads << " solid " << solid << " dt " << dt;
          ASSERT_EQ(prev[i], s.pos[i]) << "particle " << i;
          const int bi = s.bins.block[i];
          const Int3 o = s.topo.origin(static_cast<std::size_t>(bi));
          const Vec3f mid = s.pos[i] + 0.5f * (p[i] - s.pos[i]);  // about the midpoint
          for (int ax = 0; ax < 3; ++ax) {
            const int c = static_cast<int>(std::floor(mid[ax] / s.h)) - (ax == 0 ? o.x : ax == 1 ? o.y : o.z);
            if (c < -1 || c > 8) {
              ++moved_out;
              break;
            }
          }
        }
        if (dt > 0.1) {
          EXPECT_GT(moved_out, 0u) << "no midpoint left the window: the general lookup is untested";
        }
      }
  }
}

// Level set of one particle at a cell centre: phi = |x_c - x_p| - r exactly (float, 1e-6).
TEST(LiquidLevelSet, SingleParticleDistances) {
  Blob s;
  s.pos = {{0.35f, 0.35f, 0.35f}};
  s.vel = {{0, 0, 0}};
  s.build();
  std::vector<float> phi;
  const double r = 0.0875;
  liquid_level_set(s.topo, s.h, s.bins, r, phi);
  const long c = s.topo.cell_index({3, 3, 3}, -1), n = s.topo.cell_index({4, 3, 3}, -1), d = s.topo.cell_index({4, 4, 3}, -1);
  EXPECT_NEAR(phi[static_cast<std::size_t>(c)], -r, 1e-6);
  EXPECT_NEAR(phi[static_cast<std::size_t>(n)], 0.1 - r, 1e-6);
  EXPECT_NEAR(phi[static_cast<std::size_t>(d)], 0.1 * std::sqrt(2.0) - r, 1e-6);
  const long far = s.topo.cell_index({6, 3, 3}, -1);
  EXPECT_GT(phi[static_cast<std::size_t>(far)], 0.0f);
}

// The level set (nearest cells first, stopping when no farther cell can be nearer)
// against the brute-force scan of every particle of the 27 cells: bitwise, since the
// minimum is exact whatever the order. Sparse particles so that many voxels have a few
// occupied neighbours (where the early stop matters).
TEST(LiquidLevelSet, BitwiseEqualToFullNeighbourhoodScan) {
  Blob s = random_blob(3000, 14);
  const double r = 0.0875;
  std::vector<float> phi;
  liquid_level_set(s.topo, s.h, s.bins, r, phi);
  std::map<std::array<int, 3>, std::vector<std::size_t>> in_cell;
  for (std::size_t i = 0; i < s.pos.size(); ++i)
    in_cell[{static_cast<int>(std::floor(s.pos[i].x / s.h)), static_cast<int>(std::floor(s.pos[i].y / s.h)),
             static_cast<int>(std::floor(s.pos[i].z / s.h))}].push_back(i);
  std::size_t partial = 0;
  for (std::size_t b = 0; b < s.topo.num_blocks(); ++b)
    for (int l = 0; l < kBlockVoxels; ++l) {
      const std::size_t id = b * kBlockVoxels + static_cast<std::size_t>(l);
      if (!s.topo.active(id)) continue;
      const Int3 o = s.topo.origin(b), c = local_coord(l);
      const int x = o.x + c.x, y = o.y + c.y, z = o.z + c.z;
      const double cx = (x + 0.5) * s.h, cy = (y + 0.5) * s.h, cz = (z + 0.5) * s.h;
      int occupied = 0;
      double best2 = 1e30;
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz) {
            auto it = in_cell.find({x + dx, y + dy, z + dz});
            if (it == in_cell.end()) continue;
            ++occupied;
            for (std::size_t i : it->second) {
              const double ex = s.pos[i].x - cx, ey = s.pos[i].y - cy, ez = s.pos[i].z - cz;
              best2 = std::min(best2, ex * ex + ey * ey + ez * ez);
            }
          }
      const float want = occupied == 27 ? static_cast<float>(-s.h)
                         : occupied == 0 ? static_cast<float>(s.h)
                                         : static_cast<float>(std::min(std::sqrt(best2) - r, s.h));
      partial += occupied > 0 && occupied < 27 ? 1 : 0;
      ASSERT_EQ(phi[id], want) << "voxel " << x << " " << y << " " << z;
    }
  EXPECT_GT(partial, 1000u);
}

// Seeding: 8 per voxel in a box aligned with the grid (exact count), inside the region,
// and the count limit keeps the lowest particles.
TEST(Seed, EightPerVoxelAndLimits) {
  const Eigen::AlignedBox3d box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.4, 0.3, 0.2));
  auto region = [&](const Eigen::Vector3d& x) { return sdf::box(x, box.min(), box.max()); };
  auto p = seed_particles(region, box, 0.1);
  EXPECT_EQ(p.size(), 4u * 3u * 2u * 8u);
  for (const Vec3f& x : p) EXPECT_LT(region(Eigen::Vector3d(x.x, x.y, x.z)), 0);
  SeedOptions o;
  o.max_count = 50;
  auto q = seed_particles(region, box, 0.1, o);
  ASSERT_EQ(q.size(), 50u);
  for (const Vec3f& x : q) EXPECT_LT(x.z, 0.1f);  // all from the lowest voxel layer (96 particles)
  o.max_count = 0;
  o.max_height = 0.1;
  EXPECT_EQ(seed_particles(region, box, 0.1, o).size(), 96u);
  EXPECT_EQ(seed_particles(region, box, 0.1, o), seed_particles(region, box, 0.1, o));  // fixed seed
}

namespace {
// solid_boundary_faces as first written, cell by cell (the definition the row-wise kernel
// must reproduce flag for flag).
void reference_boundary_faces(const SparseTopology& topo, const FaceArrays& fraction, FaceFlags& boundary) {
  const std::size_t nb = topo.num_blocks(), nc = topo.num_cells();
  std::vector<uint8_t> open(nc, 0);
  constexpr long stride[3] = {64, 8, 1};
  // Index of the cell next to (block k, local l) along axis at sign s, or -1.
  auto across = [&](std::size_t k, int l, const int side[3][2], int axis, int s) -> long {
    const Int3 c = local_coord(l);
    const int cc[3] = {c.x, c.y, c.z};
    const long id = static_cast<long>(k) * kBlockVoxels + l;
    if (s < 0) {
      if (cc[axis] > 0) return id - stride[axis];
      return side[axis][0] < 0 ? -1 : static_cast<long>(side[axis][0]) * kBlockVoxels + l + 7 * stride[axis];
    }
    if (cc[axis] < kBlockDim - 1) return id + stride[axis];
    return side[axis][1] < 0 ? -1 : static_cast<long>(side[axis][1]) * kBlockVoxels + l - 7 * stride[axis];
  };
  auto sides = [&](std::size_t k, int side[3][2]) {
    for (int axis = 0; axis < 3; ++axis)
      for (int s = 0; s < 2; ++s) {
        int d[3] = {0, 0, 0};
        d[axis] = s ? 1 : -1;
        side[axis][s] = topo.neighbour(k, d[0], d[1], d[2]);
      }
  };
  {
    for (std::size_t k = 0; k < nb; ++k) {
      int side[3][2];
      sides(k, side);
      for (int l = 0; l < kBlockVoxels; ++l) {
        const std::size_t id = k * kBlockVoxels + static_cast<std::size_t>(l);
        bool o = false;
        for (std::size_t ax = 0; ax < 3 && !o; ++ax) {
          o = fraction[ax][id] > 0.0f;
          const long up = across(k, l, side, static_cast<int>(ax), +1);
          o = o || (up >= 0 && fraction[ax][static_cast<std::size_t>(up)] > 0.0f);
        }
        open[id] = o ? 1 : 0;
      }
    }
  }
  for (std::size_t ax = 0; ax < 3; ++ax) boundary[ax].assign(nc, 0);
  {
    for (std::size_t k = 0; k < nb; ++k) {
      int side[3][2];
      sides(k, side);
      for (int l = 0; l < kBlockVoxels; ++l) {
        const std::size_t id = k * kBlockVoxels + static_cast<std::size_t>(l);
        for (std::size_t ax = 0; ax < 3; ++ax) {
          if (fraction[ax][id] > 0.0f) continue;
          const long lo = across(k, l, side, static_cast<int>(ax), -1);
          boundary[ax][id] = (open[id] || (lo >= 0 && open[static_cast<std::size_t>(lo)])) ? 1 : 0;
        }
      }
    }
  }
}
}  // namespace

// Random fractions (half of them exactly 0, some NaN, negative or tiny) on a topology with
// missing neighbour blocks: the same flags as the per-cell definition, serial and threaded.
// Flags are exact, so the comparison is equality.
TEST(SolidBoundaryFaces, SameAsPerCellDefinition) {
  Blob s = random_blob(3000, 21);
  const std::size_t nc = s.topo.num_cells();
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> pick(0, 9);
  FaceArrays fr;
  for (auto& f : fr) {
    f.resize(nc);
    for (float& x : f) {
      const int p = pick(rng);
      x = p < 5 ? 0.0f : p == 5 ? std::nanf("") : p == 6 ? -0.25f : p == 7 ? 1e-30f : 0.5f;
    }
  }
  FaceFlags want, got, serial;
  reference_boundary_faces(s.topo, fr, want);
  solid_boundary_faces(s.topo, fr, got, true);
  solid_boundary_faces(s.topo, fr, serial, false);
  std::size_t on = 0;
  for (std::size_t a = 0; a < 3; ++a) {
    ASSERT_EQ(got[a], want[a]) << "axis " << a;
    ASSERT_EQ(serial[a], want[a]) << "axis " << a;
    for (uint8_t v : want[a]) on += v;
  }
  EXPECT_GT(on, nc / 20);  // the flags are not all off (a test that could not fail)
  EXPECT_GT(s.topo.num_blocks(), 8u);
}
