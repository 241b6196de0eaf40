#include "kernels/pressure.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>
#include <random>

#include "kernels/solids.h"

using namespace decant::kernels;

namespace {

// A box of liquid cells [0,nx) x [0,ny) x [0,nz) in walls [0, n h]^3 (closed sides and
// floor), with the free surface at z = depth given analytically as phi = z - depth.
struct Tank {
  double h = 0.1;
  int nx = 10, ny = 8, nz = 12;
  double depth = 0.8;
  SparseTopology topo;
  FaceArrays fraction, u_solid, u;
  std::vector<float> phi, pressure;
  FaceFlags valid;
  PressureWorkspace ws;

  Tank() : Tank(10, 8, 12, 0.8) {}
  // A larger tank (rows above the kernels' parallel grains, so that `threaded` splits).
  Tank(int x, int y, int z, double d) : nx(x), ny(y), nz(z), depth(d) {
    std::vector<Int3> cells;
    for (int i = 0; i < nx; ++i)
      for (int j = 0; j < ny; ++j)
        for (int k = 0; k < nz; ++k) cells.push_back({i, j, k});
    topo.rebuild(cells, 2);
    SolidSet set;
    set.walls = {true, Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(nx * h, ny * h, nz * h)};
    solid_face_fractions(topo, h, set, fraction, u_solid);
    phi.resize(topo.num_cells());
    for (std::size_t b = 0; b < topo.num_blocks(); ++b)
      for (int l = 0; l < kBlockVoxels; ++l) {
        const Int3 o = topo.origin(b), c = local_coord(l);
        const int i = o.x + c.x, j = o.y + c.y, k = o.z + c.z;
        const bool inside = i >= 0 && i < nx && j >= 0 && j < ny && k >= 0;
        phi[b * kBlockVoxels + static_cast<std::size_t>(l)] = inside ? static_cast<float>((k + 0.5) * h - depth) : 1.0f;
      }
    for (auto& a : u) a.assign(topo.num_cells(), 0.0f);
  }
  float q(int i, int j, int k) const { return pressure[static_cast<std::size_t>(topo.cell_index({i, j, k}, -1))]; }
};

}  // namespace

// Hydrostatics: after gravity (u_z = -g dt everywhere) the projection must give
// q = g dt (depth - z_c) / h in every liquid cell and zero velocity on every projected
// face: the ghost-fluid discretization is exact for a flat surface, so only the solver
// tolerance (1e-8 here) limits it: 1e-5 of g dt.
TEST(Pressure, HydrostaticTankIsExact) {
  Tank t;
  const float gdt = 9.81f * 0.01f;
  for (auto& x : t.u[2]) x = -gdt;
  PressureOptions o;
  o.tolerance = 1e-8;
  const PressureResult r = project(t.topo, t.phi, t.fraction, t.u_solid, t.u, t.pressure, t.valid, o, t.ws);
  EXPECT_LE(r.residual, 1e-8);
  EXPECT_EQ(r.unknowns, static_cast<std::size_t>(t.nx * t.ny * 8));  // cells with z_c < 0.8
  for (int k = 0; k < 8; ++k) EXPECT_NEAR(t.q(3, 4, k), gdt * (t.depth - (k + 0.5) * t.h) / t.h, 1e-5 * gdt) << k;
  for (int a = 0; a < 3; ++a)
    for (std::size_t i = 0; i < t.u[static_cast<std::size_t>(a)].size(); ++i)
      if (t.valid[static_cast<std::size_t>(a)][i]) {
        ASSERT_NEAR(t.u[static_cast<std::size_t>(a)][i], 0.0f, 1e-5 * gdt);
      }
}

// A random velocity field becomes discretely divergence-free: the recomputed divergence
// is the solver residual, so |div|_2 <= tolerance |div_0|_2 (plus float rounding of the
// face velocities, 1e-6 relative).
TEST(Pressure, RandomFieldBecomesDivergenceFree) {
  Tank t;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> d(-1, 1);
  for (auto& a : t.u)
    for (auto& x : a) x = d(rng);
  auto norm = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x * x;
    return std::sqrt(s);
  };
  const double before = norm(liquid_divergence(t.topo, t.phi, t.fraction, t.u_solid, t.u));
  PressureOptions o;
  const PressureResult r = project(t.topo, t.phi, t.fraction, t.u_solid, t.u, t.pressure, t.valid, o, t.ws);
  const double after = norm(liquid_divergence(t.topo, t.phi, t.fraction, t.u_solid, t.u));
  EXPECT_LE(r.residual, o.tolerance);
  EXPECT_LE(after, (o.tolerance + 1e-6) * before);
  EXPECT_GT(r.levels, 1);
}

// Multigrid-preconditioned CG needs fewer iterations than Jacobi-PCG on the same system
// and both reach the tolerance; bitwise identical with one thread and with several.
TEST(Pressure, MultigridBeatsJacobiAndIsDeterministic) {
  struct Out {
    PressureResult r;
    std::vector<float> pressure;
    FaceArrays u;
    FaceFlags valid;
  };
  auto run = [](Preconditioner p, bool threaded, int threads, bool large) {
    tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(threads));
    Tank t = large ? Tank(40, 24, 24, 1.6) : Tank();
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> d(-1, 1);
    for (auto& a : t.u)
      for (auto& x : a) x = d(rng);
    PressureOptions o;
    o.preconditioner = p;
    const PressureResult r = project(t.topo, t.phi, t.fraction, t.u_solid, t.u, t.pressure, t.valid, o, t.ws, threaded);
    return Out{r, t.pressure, t.u, t.valid};
  };
  for (bool large : {false, true}) {
    SCOPED_TRACE(large ? "40 x 24 x 16 rows" : "10 x 8 x 8 rows");
    const Out mg = run(Preconditioner::kMultigrid, true, 2, large);
    const Out jac = run(Preconditioner::kJacobi, true, 2, large);
    EXPECT_LE(mg.r.residual, 1e-5);
    EXPECT_LE(jac.r.residual, 1e-5);
    EXPECT_LT(mg.r.iterations, jac.r.iterations);
    if (large) {
      EXPECT_GT(mg.r.unknowns, 8192u);  // several det_sum chunks and parallel tasks
    }
    // bitwise with one thread and with two, for both preconditioners
    for (Preconditioner p : {Preconditioner::kMultigrid, Preconditioner::kJacobi}) {
      const Out& two = p == Preconditioner::kMultigrid ? mg : jac;
      const Out one = run(p, false, 1, large);
      EXPECT_EQ(one.r.iterations, two.r.iterations);
      EXPECT_EQ(one.r.residual, two.r.residual);
      EXPECT_EQ(one.pressure, two.pressure);
      EXPECT_EQ(one.u, two.u);
      EXPECT_EQ(one.valid, two.valid);
    }
  }
}

// The projection updates exactly the faces the method defines, no more and no fewer:
// every open face (fraction w > 0) with a liquid cell on either side gets -grad q and is
// valid iff w >= min_valid_fraction; every other face keeps its velocity bitwise and is
// invalid. (The update visits liquid rows and their upper neighbours instead of every
// cell; this is the definition it replaced, checked face by face, including the faces
// above the free surface whose only liquid cell is below.)
TEST(Pressure, UpdatesExactlyTheOpenFacesBesideTheLiquid) {
  Tank t(20, 12, 14, 0.75);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> d(-1, 1);
  for (auto& a : t.u)
    for (auto& x : a) x = d(rng);
  const FaceArrays u0 = t.u;
  PressureOptions opt;
  project(t.topo, t.phi, t.fraction, t.u_solid, t.u, t.pressure, t.valid, opt, t.ws);
  std::size_t updated = 0, kept = 0, above_surface = 0;
  for (std::size_t b = 0; b < t.topo.num_blocks(); ++b)
    for (int l = 0; l < kBlockVoxels; ++l) {
      const std::size_t id = b * kBlockVoxels + static_cast<std::size_t>(l);
      const Int3 o = t.topo.origin(b), lc0 = local_coord(l);
      const Int3 c{o.x + lc0.x, o.y + lc0.y, o.z + lc0.z};
      for (int axis = 0; axis < 3; ++axis) {
        const std::size_t ax = static_cast<std::size_t>(axis);
        Int3 lc = c;
        (axis == 0 ? lc.x : axis == 1 ? lc.y : lc.z) -= 1;
        const long lo = t.topo.cell_index(lc, -1);
        const float w = t.fraction[ax][id];
        const bool liquid_here = t.phi[id] < 0, liquid_below = lo >= 0 && t.phi[static_cast<std::size_t>(lo)] < 0;
        const bool update = lo >= 0 && w > 0 && (liquid_here || liquid_below);
        if (update) {
          ++updated;
          if (!liquid_here) ++above_surface;
          ASSERT_EQ(t.valid[ax][id], w >= opt.min_valid_fraction ? 1 : 0) << id << " axis " << axis;
        } else {
          ++kept;
          ASSERT_EQ(t.valid[ax][id], 0) << id << " axis " << axis;
          ASSERT_EQ(t.u[ax][id], u0[ax][id]) << id << " axis " << axis;
        }
        if (!liquid_here) {
          ASSERT_EQ(t.pressure[id], 0.0f);
        }
      }
    }
  EXPECT_GT(updated, 0u);
  EXPECT_GT(kept, 0u);
  EXPECT_GT(above_surface, 0u);  // the faces only the row below can reach
}

// A moving floor (a piston at speed V, given as the solid velocity of the closed floor
// faces) lifts the liquid column rigidly: every projected z-face gets u_z = V and the
// other components stay 0 (exact solution; solver tolerance 1e-8: 1e-5 V).
TEST(Pressure, MovingSolidEntersTheBoundaryCondition) {
  Tank t;
  const float V = 0.3f;
  for (std::size_t i = 0; i < t.u_solid[2].size(); ++i)
    if (t.fraction[2][i] < 0.5f) t.u_solid[2][i] = V;
  // Make the walls of the sides static and the floor the piston: only z-faces below z=h/2.
  for (std::size_t b = 0; b < t.topo.num_blocks(); ++b)
    for (int l = 0; l < kBlockVoxels; ++l)
      if (t.topo.origin(b).z + local_coord(l).z != 0) t.u_solid[2][b * kBlockVoxels + static_cast<std::size_t>(l)] = 0;
  PressureOptions o;
  o.tolerance = 1e-8;
  const PressureResult r = project(t.topo, t.phi, t.fraction, t.u_solid, t.u, t.pressure, t.valid, o, t.ws);
  EXPECT_LE(r.residual, 1e-8) << r.iterations;
  for (int k = 1; k < 8; ++k) EXPECT_NEAR(t.u[2][static_cast<std::size_t>(t.topo.cell_index({4, 4, k}, -1))], V, 1e-5 * V);
  EXPECT_NEAR(t.u[0][static_cast<std::size_t>(t.topo.cell_index({4, 4, 3}, -1))], 0.0f, 1e-5 * V);
}

// Extrapolation: a field valid on one half spreads into the band as the neighbours' mean
// (a constant stays exact), `layers` faces deep and no further.
TEST(Extrapolate, ConstantSpreadsLayerByLayer) {
  SparseTopology topo;
  std::vector<Int3> cells;
  for (int i = 0; i < 4; ++i) cells.push_back({i, 0, 0});
  topo.rebuild(cells, 4);
  FaceArrays u;
  FaceFlags valid;
  for (int a = 0; a < 3; ++a) {
    u[static_cast<std::size_t>(a)].assign(topo.num_cells(), 0.0f);
    valid[static_cast<std::size_t>(a)].assign(topo.num_cells(), 0);
  }
  const long c0 = topo.cell_index({0, 0, 0}, -1);
  u[0][static_cast<std::size_t>(c0)] = 2.5f;
  valid[0][static_cast<std::size_t>(c0)] = 1;
  extrapolate_velocity(topo, u, valid, 2);
  EXPECT_EQ(u[0][static_cast<std::size_t>(topo.cell_index({1, 0, 0}, -1))], 2.5f);
  EXPECT_EQ(u[0][static_cast<std::size_t>(topo.cell_index({1, 1, 0}, -1))], 2.5f);
  EXPECT_EQ(valid[0][static_cast<std::size_t>(topo.cell_index({3, 0, 0}, -1))], 0);  // 3 faces away: not reached
}

// The frontier extrapolation (bit masks, only faces next to a valid one are visited)
// against the definition, visiting every active face each layer: an invalid face with m
// valid 6-neighbours (previous layer's flags) takes their mean, summed in double in the
// order -x, +x, -y, +y, -z, +z. Bitwise, on random flags over blocks that touch across
// every side (cells from -9 to 20: several blocks per axis, negative coordinates).
TEST(Extrapolate, FrontierEqualsVisitingEveryFace) {
  SparseTopology topo;
  std::mt19937 rng(21);
  std::uniform_int_distribution<int> cd(-9, 20);
  std::vector<Int3> cells;
  for (int i = 0; i < 400; ++i) cells.push_back({cd(rng), cd(rng), cd(rng)});
  topo.rebuild(cells, 2);
  std::uniform_real_distribution<float> val(-1.0f, 1.0f);
  FaceArrays u;
  FaceFlags valid;
  for (std::size_t a = 0; a < 3; ++a) {
    u[a].resize(topo.num_cells());
    valid[a].resize(topo.num_cells());
    for (std::size_t i = 0; i < topo.num_cells(); ++i) {
      u[a][i] = val(rng);
      valid[a][i] = topo.active(i) && rng() % 7 == 0 ? 1 : 0;
    }
  }
  FaceArrays ru = u;
  FaceFlags rv = valid;
  const int layers = 3;
  for (int layer = 0; layer < layers; ++layer) {
    const FaceFlags old = rv;
    for (std::size_t b = 0; b < topo.num_blocks(); ++b)
      for (int l = 0; l < kBlockVoxels; ++l) {
        const std::size_t id = b * kBlockVoxels + static_cast<std::size_t>(l);
        if (!topo.active(id)) continue;
        const Int3 o = topo.origin(b), c = local_coord(l);
        const Int3 g{o.x + c.x, o.y + c.y, o.z + c.z};
        for (std::size_t a = 0; a < 3; ++a) {
          if (old[a][id]) continue;
          double sum = 0;
          int m = 0;
          for (int d = 0; d < 6; ++d) {
            Int3 n = g;
            const int s = d % 2 ? 1 : -1;
            (d / 2 == 0 ? n.x : d / 2 == 1 ? n.y : n.z) += s;
            const long j = topo.cell_index(n, -1);
            if (j >= 0 && old[a][static_cast<std::size_t>(j)]) {
              sum += ru[a][static_cast<std::size_t>(j)];
              ++m;
            }
          }
          if (m > 0) {
            ru[a][id] = static_cast<float>(sum / m);
            rv[a][id] = 1;
          }
        }
      }
  }
  extrapolate_velocity(topo, u, valid, layers);
  std::size_t filled = 0;
  for (std::size_t a = 0; a < 3; ++a)
    for (std::size_t i = 0; i < topo.num_cells(); ++i) {
      ASSERT_EQ(valid[a][i], rv[a][i]) << "component " << a << " face " << i;
      ASSERT_EQ(u[a][i], ru[a][i]) << "component " << a << " face " << i;
      filled += rv[a][i];
    }
  EXPECT_GT(filled, topo.active_voxels());  // the layers reached well beyond the seeds
}

// Faces mostly closed by a solid carry an ill-determined projected velocity: their flux
// w u barely enters the system, and next to air the ghost fluid's update u -= q_c / theta
// makes it many times the liquid's speed when w / theta does not dominate the cell's row
// (kernels/pressure.h, min_valid_fraction; in the paper bottle 2.5-8.5 m/s next to liquid
// below 0.7 m/s). The tank with its free surface 0.02 voxel above the top cells' centres
// (theta = 0.02) and the top faces of every other column 95% closed (w = 0.05, as a lid
// with holes), a random field in [-1, 1] m/s: with the floor at 0 those faces are marked
// valid and carry > 3 m/s (measured below); with the default floor (0.1) they are left to
// extrapolation and every valid face stays within 3 m/s (the projected unit random field
// on the open faces: measured 2.4).
TEST(Pressure, MostlyClosedFacesAreLeftToExtrapolation) {
  auto run = [](double min_valid) {
    Tank t;
    t.depth = 0.652;
    for (std::size_t b = 0; b < t.topo.num_blocks(); ++b)
      for (int l = 0; l < kBlockVoxels; ++l) {
        const Int3 o = t.topo.origin(b), c = local_coord(l);
        const int i = o.x + c.x, j = o.y + c.y, k = o.z + c.z;
        const std::size_t id = b * kBlockVoxels + static_cast<std::size_t>(l);
        const bool inside = i >= 0 && i < t.nx && j >= 0 && j < t.ny && k >= 0;
        t.phi[id] = inside ? static_cast<float>((k + 0.5) * t.h - t.depth) : 1.0f;
        if (inside && k == 7 && (i + j) % 2 == 0) t.fraction[2][id] = 0.05f;  // the face below cell k = 7
      }
    std::mt19937 rng(5);
    std::uniform_real_distribution<float> d(-1, 1);
    for (auto& a : t.u)
      for (auto& x : a) x = d(rng);
    PressureOptions o;
    o.min_valid_fraction = min_valid;
    const PressureResult r = project(t.topo, t.phi, t.fraction, t.u_solid, t.u, t.pressure, t.valid, o, t.ws);
    EXPECT_LE(r.residual, o.tolerance);
    double worst = 0;
    std::size_t left = 0;
    for (std::size_t a = 0; a < 3; ++a)
      for (std::size_t i = 0; i < t.u[a].size(); ++i) {
        if (t.valid[a][i]) worst = std::max(worst, static_cast<double>(std::abs(t.u[a][i])));
        if (t.fraction[a][i] > 0 && t.fraction[a][i] < 0.1f && !t.valid[a][i]) ++left;
      }
    return std::make_pair(worst, left);
  };
  const auto [now, left] = run(0.1);
  const auto [old, old_left] = run(0.0);
  std::printf("valid faces max |u|: %.2f m/s (fraction floor 0.1), %.2f m/s (floor 0); faces left to extrapolation %zu\n",
              now, old, left);
  EXPECT_LE(now, 3.0);
  EXPECT_EQ(left, 40u);  // half of the 10 x 8 columns
  EXPECT_EQ(old_left, 0u);
  EXPECT_GT(old, 3.0);
}
