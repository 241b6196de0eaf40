// Tests of the variational viscosity solve (kernels/viscosity_solve.h): the discrete
// operator against its algebraic properties (symmetry, rigid null space, dissipation) and
// the solve against analytic steady flows between plates. Each states its tolerance.
#include "kernels/viscosity_solve.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>

#include "kernels/solids.h"

using namespace decant::kernels;

namespace {

// A topology over the cells of [lo, hi) (cell coordinates), dilated by 2, with phi from an
// analytic signed distance (clamped to +-h like the engine's level set) and open space or
// walls for the solids.
struct Grid {
  double h = 0.05;
  SparseTopology topo;
  std::vector<float> phi;
  FaceArrays fraction, u_solid, u;

  Grid(Int3 lo, Int3 hi, double h_, const std::function<double(const Eigen::Vector3d&)>& sdf,
       const SolidSet* solids = nullptr)
      : h(h_) {
    std::vector<Int3> cells;
    for (int i = lo.x; i < hi.x; ++i)
      for (int j = lo.y; j < hi.y; ++j)
        for (int k = lo.z; k < hi.z; ++k) cells.push_back({i, j, k});
    topo.rebuild(cells, 2);
    const std::size_t nc = topo.num_cells();
    phi.resize(nc);
    for (std::size_t b = 0; b < topo.num_blocks(); ++b)
      for (int l = 0; l < kBlockVoxels; ++l) {
        const Eigen::Vector3d x = centre(b * kBlockVoxels + static_cast<std::size_t>(l));
        phi[b * kBlockVoxels + static_cast<std::size_t>(l)] = static_cast<float>(std::clamp(sdf(x), -h, h));
      }
    if (solids) {
      solid_face_fractions(topo, h, *solids, fraction, u_solid, false);
    } else {
      for (auto& f : fraction) f.assign(nc, 1.0f);
      for (auto& f : u_solid) f.assign(nc, 0.0f);
    }
    for (auto& f : u) f.assign(nc, 0.0f);
  }
  // Every face velocity uniform in [-1, 1] from a fixed seed (a right-hand side with
  // every frequency present).
  void randomize_velocity(unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> d(-1, 1);
    for (auto& a : u)
      for (float& x : a) x = d(rng);
  }
  Int3 coord(std::size_t cell) const {
    const Int3 o = topo.origin(cell / kBlockVoxels), c = local_coord(static_cast<int>(cell % kBlockVoxels));
    return {o.x + c.x, o.y + c.y, o.z + c.z};
  }
  Eigen::Vector3d centre(std::size_t cell) const {
    const Int3 c = coord(cell);
    return (Eigen::Vector3d(c.x, c.y, c.z) + Eigen::Vector3d::Constant(0.5)) * h;
  }
  // Centre of the lower `axis` face of `cell`.
  Eigen::Vector3d face(int axis, std::size_t cell) const {
    Eigen::Vector3d x = centre(cell);
    x[axis] -= 0.5 * h;
    return x;
  }
  // The unknowns' values of a velocity field.
  std::vector<double> sample(const ViscositySystem& s, const std::function<Eigen::Vector3d(const Eigen::Vector3d&)>& f) const {
    std::vector<double> x(s.unknowns());
    for (std::size_t r = 0; r < x.size(); ++r) x[r] = f(face(s.row_axis(r), s.row_cell(r)))[s.row_axis(r)];
    return x;
  }
};

double dot(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}
double max_abs(const std::vector<double>& a) {
  double m = 0;
  for (double v : a) m = std::max(m, std::abs(v));
  return m;
}

double ball(const Eigen::Vector3d& x, const Eigen::Vector3d& c, double r) { return (x - c).norm() - r; }

std::vector<double> random_vector(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> d(-1, 1);
  std::vector<double> v(n);
  for (double& x : v) x = d(rng);
  return v;
}

}  // namespace

// Symmetry: x^T A y = y^T A x for random x, y, on a ball of liquid resting against a wall
// off the grid planes (Dirichlet faces, theta != 1/2) with a viscosity that varies per
// cell. A is assembled from the same float coefficients in S and S^T, so the two sides
// differ only by the rounding of the two sums: tolerance 1e-12 relative.
TEST(ViscositySolve, OperatorIsSymmetric) {
  SolidSet walls;
  walls.walls = {true, Eigen::Vector3d(-0.013, -1, -1), Eigen::Vector3d(1, 1, 1)};
  Grid g({-2, -6, -6}, {10, 6, 6}, 0.05, [](const Eigen::Vector3d& x) { return ball(x, Eigen::Vector3d(0.2, 0, 0), 0.24); },
         &walls);
  std::vector<float> mu(g.topo.num_cells());
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> d(0.1f, 2.0f);
  for (float& m : mu) m = d(rng);
  ViscosityParams p{g.h, 0.01, 1000.0, 0.0, mu};
  ViscositySystem s;
  s.build(g.topo, p, g.phi, g.fraction, {});
  ASSERT_GT(s.unknowns(), 1000u);
  std::size_t dirichlet_next_to_liquid = 0;
  for (std::size_t c = 0; c < g.topo.num_cells(); ++c)
    if (s.dirichlet(0, c) && g.phi[c] < 0) ++dirichlet_next_to_liquid;
  EXPECT_GT(dirichlet_next_to_liquid, 0u);  // the wall is in the system
  for (unsigned seed = 1; seed <= 3; ++seed) {
    const std::vector<double> x = random_vector(s.unknowns(), seed), y = random_vector(s.unknowns(), seed + 100);
    std::vector<double> Ax, Ay;
    s.apply(x, Ax, true);
    s.apply(y, Ay, true);
    const double xAy = dot(x, Ay), yAx = dot(y, Ax);
    EXPECT_NEAR(xAy, yAx, 1e-12 * std::sqrt(dot(x, Ax) * dot(y, Ay))) << seed;
  }
}

// Rigid motions cost nothing: K (the stress part) maps a translation and a rotation about
// an arbitrary point to zero on a free ball in open space, while a shear flow of the same
// magnitude does not (so the check can fail). Rigid fields are linear, for which the
// discrete strains are exact: only rounding remains, tolerance 1e-10 of the shear response.
TEST(ViscositySolve, RigidMotionsAreInTheNullSpace) {
  Grid g({-6, -6, -6}, {6, 6, 6}, 0.05, [](const Eigen::Vector3d& x) { return ball(x, Eigen::Vector3d(0.01, -0.02, 0.0), 0.26); });
  ViscosityParams p{g.h, 0.01, 1000.0, 0.5, {}};
  ViscositySystem s;
  s.build(g.topo, p, g.phi, g.fraction, {});
  const Eigen::Vector3d w(0.3, -0.5, 0.7), c(0.04, 0.1, -0.03), v(1, 2, 3);
  const auto shear = g.sample(s, [](const Eigen::Vector3d& x) { return Eigen::Vector3d(x.y() * 10, 0, 0); });
  const auto trans = g.sample(s, [&](const Eigen::Vector3d&) { return v; });
  const auto rot = g.sample(s, [&](const Eigen::Vector3d& x) { return Eigen::Vector3d(w.cross(x - c)); });
  std::vector<double> Ks, Kt, Kr;
  s.apply(shear, Ks, false);
  s.apply(trans, Kt, false);
  s.apply(rot, Kr, false);
  const double ref = max_abs(Ks);
  EXPECT_GT(ref, 1e-4);
  EXPECT_LE(max_abs(Kt), 1e-10 * ref);
  EXPECT_LE(max_abs(Kr), 1e-10 * ref);
}

// Dissipation: x^T K x >= 0 for random x (K is a weighted sum of squares; rounding only:
// tolerance -1e-14 |x|^2), and a solve with solids at rest never raises the kinetic energy
// sum m u^2: (M + K)^-1 M is a contraction in the M-norm. The solve tolerance 1e-10
// bounds the error of the energy by ~1e-9 relative; the viscous loss must also be real
// (> 1% for this random field at mu = 5 Pa s).
TEST(ViscositySolve, DissipationIsNonNegative) {
  SolidSet walls;
  walls.walls = {true, Eigen::Vector3d(-1, -1, -0.27), Eigen::Vector3d(1, 1, 1)};
  Grid g({-6, -6, -6}, {6, 6, 6}, 0.05, [](const Eigen::Vector3d& x) { return ball(x, Eigen::Vector3d(0, 0, -0.1), 0.2); },
         &walls);
  ViscosityParams p{g.h, 0.01, 1000.0, 5.0, {}};
  ViscositySystem s;
  s.build(g.topo, p, g.phi, g.fraction, {});
  for (unsigned seed = 1; seed <= 3; ++seed) {
    const auto x = random_vector(s.unknowns(), seed);
    std::vector<double> Kx;
    s.apply(x, Kx, false);
    EXPECT_GE(dot(x, Kx), -1e-14 * dot(x, x));
  }
  g.randomize_velocity(5);
  auto energy = [&] {
    double e = 0;
    for (std::size_t r = 0; r < s.unknowns(); ++r) {
      const double v = g.u[static_cast<std::size_t>(s.row_axis(r))][s.row_cell(r)];
      e += s.mass()[r] * v * v;
    }
    return e;
  };
  const double e0 = energy();
  ViscosityOptions o;
  o.tolerance = 1e-10;
  const ViscosityResult r = solve_viscosity(g.topo, p, g.phi, g.fraction, g.u_solid, g.u, o, s);
  EXPECT_LE(r.residual, 1e-10);
  const double e1 = energy();
  EXPECT_LE(e1, e0 * (1 + 1e-9));
  EXPECT_LT(e1, 0.99 * e0);
}

// mu = 0 skips the kernel: u is untouched and nothing is built.
TEST(ViscositySolve, ZeroViscositySkips) {
  Grid g({-4, -4, -4}, {4, 4, 4}, 0.05, [](const Eigen::Vector3d& x) { return ball(x, Eigen::Vector3d::Zero(), 0.15); });
  for (auto& a : g.u) std::fill(a.begin(), a.end(), 0.25f);
  ViscositySystem s;
  const ViscosityResult r = solve_viscosity(g.topo, {g.h, 0.01, 1000.0, 0.0, {}}, g.phi, g.fraction, g.u_solid, g.u, {}, s);
  EXPECT_TRUE(r.skipped);
  EXPECT_EQ(r.unknowns, 0u);
  for (const auto& a : g.u)
    for (float v : a) ASSERT_EQ(v, 0.25f);
}

namespace {

// Liquid between plates y = 0 and y = H (walls on grid planes), a slab of length L (x) and
// thickness Z (z) with free surfaces at its x and z ends. The x-velocity profile is taken
// across the middle (x = L/2), where the ends' influence has decayed (~exp(-pi L / 2H)).
struct Channel {
  static constexpr int kH = 16, kL = 96, kZ = 4;
  double h = 0.01;
  SolidSet walls;
  std::unique_ptr<Grid> g;
  Channel() {
    walls.walls = {true, Eigen::Vector3d(-10, 0, -10), Eigen::Vector3d(10, kH * h, 10)};
    const Eigen::Vector3d lo(0, -1, 0), hi(kL * h, 1, kZ * h);
    g = std::make_unique<Grid>(Int3{0, 0, 0}, Int3{kL, kH, kZ}, h,
                               [lo, hi](const Eigen::Vector3d& x) { return sdf::box(x, lo, hi); }, &walls);
  }
  // Relative L2 error of u_x over the column (i = L/2, all j, k = Z/2) against f(y).
  double error(const std::function<double(double)>& f) const {
    double e = 0, n = 0;
    for (int j = 0; j < kH; ++j) {
      const long c = g->topo.cell_index({kL / 2, j, kZ / 2}, -1);
      const double y = (j + 0.5) * h, v = g->u[0][static_cast<std::size_t>(c)];
      e += (v - f(y)) * (v - f(y));
      n += f(y) * f(y);
    }
    return std::sqrt(e / n);
  }
};

}  // namespace

// Poiseuille: a body force g along x (u* = g dt) and one implicit step of dt = 1e3 s
// reach the steady state mu u'' = -rho g (the transient decays like exp(-dt nu pi^2/H^2),
// i.e. completely). Analytic profile u = rho g y (H - y) / (2 mu). The discretization is
// second order (no-slip on the wall planes through theta = 1/2): the bound is 5%
// L2; the measured error is ~0.4%.
TEST(ViscositySolve, PoiseuilleBetweenPlatesMatchesTheAnalyticProfile) {
  Channel ch;
  const double mu = 1.0, rho = 1000.0, g = 0.01, dt = 1e3, H = Channel::kH * ch.h;
  for (float& v : ch.g->u[0]) v = static_cast<float>(g * dt);
  ViscosityOptions o;
  o.tolerance = 1e-9;
  o.max_iterations = 20000;
  ViscositySystem s;
  const ViscosityResult r = solve_viscosity(ch.g->topo, {ch.h, dt, rho, mu, {}}, ch.g->phi, ch.g->fraction,
                                            ch.g->u_solid, ch.g->u, o, s);
  EXPECT_LE(r.residual, 1e-9);
  const double err = ch.error([&](double y) { return rho * g * y * (H - y) / (2 * mu); });
  RecordProperty("l2_error", std::to_string(err));
  EXPECT_LE(err, 0.05);
  std::printf("poiseuille: %d iterations, relative L2 error %.4f\n", r.iterations, err);
  // Control: with the wall treatment off (theta = 1: no-slip at the solid face centres,
  // h/2 inside the plates) the same check fails, so it measures the boundary condition.
  Channel st;
  for (float& v : st.g->u[0]) v = static_cast<float>(g * dt);
  o.theta_min = 1.0;
  solve_viscosity(st.g->topo, {st.h, dt, rho, mu, {}}, st.g->phi, st.g->fraction, st.g->u_solid, st.g->u, o, s);
  const double err_staircase = st.error([&](double y) { return rho * g * y * (H - y) / (2 * mu); });
  EXPECT_GT(err_staircase, 0.05);
  std::printf("poiseuille, staircase walls: relative L2 error %.4f\n", err_staircase);
}

// Couette: the upper plate moves at U along x (the solid velocity on its faces), the lower
// one rests; from rest, one step of dt = 1e3 s gives the steady linear profile U y / H.
// Tolerance 5% L2 (the issue's); linear fields are exact for the interior stencil, so the
// error measures the wall treatment and the ends.
TEST(ViscositySolve, CouetteBetweenPlatesMatchesTheAnalyticProfile) {
  Channel ch;
  const double U = 0.2, H = Channel::kH * ch.h;
  for (std::size_t c = 0; c < ch.g->topo.num_cells(); ++c)
    if (ch.g->face(0, c).y() > H) ch.g->u_solid[0][c] = static_cast<float>(U);
  ViscosityOptions o;
  o.tolerance = 1e-9;
  o.max_iterations = 20000;
  ViscositySystem s;
  const ViscosityResult r = solve_viscosity(ch.g->topo, {ch.h, 1e3, 1000.0, 1.0, {}}, ch.g->phi, ch.g->fraction,
                                            ch.g->u_solid, ch.g->u, o, s);
  EXPECT_LE(r.residual, 1e-9);
  const double err = ch.error([&](double y) { return U * y / H; });
  EXPECT_LE(err, 0.05);
  std::printf("couette: %d iterations, relative L2 error %.4f\n", r.iterations, err);
}

// The same solve with one thread and with two gives bitwise the same velocities (gathers,
// fixed-order chunked dot products, red-black multigrid smoothing, a hierarchy from sorted
// keys), with either preconditioner, and stays within a bounded iteration count at
// mu = 5 Pa s, dt = 0.01 s (tolerance 1e-6): Jacobi-PCG needs O(sqrt(1 + 24 dt mu/(rho h^2)))
// iterations, here ~ 12; the bound 60 catches a broken preconditioner.
TEST(ViscositySolve, DeterministicAcrossThreadCounts) {
  auto run = [](int threads, ViscosityPreconditioner pre) {
    tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(threads));
    SolidSet walls;
    walls.walls = {true, Eigen::Vector3d(-1, -1, -0.31), Eigen::Vector3d(1, 1, 1)};
    Grid g({-10, -10, -10}, {10, 10, 10}, 0.025,
           [](const Eigen::Vector3d& x) { return ball(x, Eigen::Vector3d(0, 0, -0.1), 0.2); }, &walls);
    g.randomize_velocity(9);
    ViscositySystem s;
    ViscosityOptions o;
    o.preconditioner = pre;
    const ViscosityResult r =
        solve_viscosity(g.topo, {g.h, 0.01, 1000.0, 5.0, {}}, g.phi, g.fraction, g.u_solid, g.u, o, s, threads > 1);
    return std::make_pair(r, g.u);
  };
  for (ViscosityPreconditioner pre : {ViscosityPreconditioner::kJacobi, ViscosityPreconditioner::kMultigrid}) {
    const auto a = run(1, pre), b = run(2, pre);
    std::printf("mu 5, h 0.025: %d iterations (%d multigrid levels), %zu unknowns\n", a.first.iterations,
                a.first.levels, a.first.unknowns);
    EXPECT_EQ(a.first.iterations, b.first.iterations);
    EXPECT_LE(a.first.iterations, 60);
    EXPECT_LE(a.first.residual, 1e-6);
    for (int k = 0; k < 3; ++k) EXPECT_EQ(a.second[static_cast<std::size_t>(k)], b.second[static_cast<std::size_t>(k)]);
  }
}

// The set-up's skip of cells clear of the liquid (ViscosityOptions::skip_far_cells) is an
// exact shortcut: against every cell's full path, the same unknowns, iterations, residual
// and velocities, bitwise, for both preconditioners. The case has what the skip decides
// on: a ball of liquid on a floor (Dirichlet faces, wall edges) plus a thin sheet across
// a block (cells clear of the liquid on both sides of it), random velocities. The sheet's
// half-thickness puts a whole layer of cell centres on each side at phi = 0.4 h (cells at
// z = (i + 1/2) h, |z - 0.2| = 1.5 h, minus 1.1 h): cells just inside the skip's h/2
// threshold, whose z-edges (four cells in the layer) carry liquid fraction 0.1. A
// threshold set too low (e.g. 0.3 h) skips those edges and changes the result; the ball's
// cells alone never put four cells of an edge in that band.
// The skip visits only the cells of per-block masks (near cells dilated by each step's
// stencil across block faces): the rows (axis, cell, order), masses, diagonal and
// Dirichlet faces are compared too, so a mask missing a cell on a block face shows as a
// missing unknown.
TEST(ViscositySolve, SkippingCellsClearOfTheLiquidIsBitwiseTheFullSetUp) {
  struct SetUp {
    ViscosityResult r;
    FaceArrays u;
    std::vector<double> mass, diag;
    std::vector<std::pair<int, std::size_t>> rows;
    std::vector<bool> dirichlet;  // per axis and cell
  };
  auto run = [](bool skip, ViscosityPreconditioner pre) {
    SolidSet walls;
    walls.walls = {true, Eigen::Vector3d(-1, -1, -0.31), Eigen::Vector3d(1, 1, 1)};
    Grid g({-12, -12, -12}, {12, 12, 12}, 0.025,
           [](const Eigen::Vector3d& x) {
             const double sheet = std::abs(x.z() - 0.2) - 0.0275;  // 1.1 h: layers at 0.4 h (see above)
             return std::min(ball(x, Eigen::Vector3d(0, 0, -0.1), 0.2), sheet);
           },
           &walls);
    g.randomize_velocity(5);
    ViscositySystem s;
    ViscosityOptions o;
    o.preconditioner = pre;
    o.skip_far_cells = skip;
    SetUp out;
    out.r = solve_viscosity(g.topo, {g.h, 0.01, 1000.0, 5.0, {}}, g.phi, g.fraction, g.u_solid, g.u, o, s);
    out.u = g.u;
    out.mass = s.mass();
    out.diag = s.diagonal();
    for (std::size_t r = 0; r < s.unknowns(); ++r) out.rows.emplace_back(s.row_axis(r), s.row_cell(r));
    for (int a = 0; a < 3; ++a)
      for (std::size_t c = 0; c < g.topo.num_cells(); ++c) out.dirichlet.push_back(s.dirichlet(a, c));
    return out;
  };
  for (ViscosityPreconditioner pre : {ViscosityPreconditioner::kJacobi, ViscosityPreconditioner::kMultigrid}) {
    const SetUp a = run(true, pre), b = run(false, pre);
    EXPECT_GT(a.r.unknowns, 1000u);
    EXPECT_EQ(a.r.unknowns, b.r.unknowns);
    EXPECT_EQ(a.r.iterations, b.r.iterations);
    EXPECT_EQ(a.r.residual, b.r.residual);
    EXPECT_EQ(a.rows, b.rows);  // the same unknowns in the same order
    EXPECT_EQ(a.mass, b.mass);
    EXPECT_EQ(a.diag, b.diag);
    EXPECT_EQ(a.dirichlet, b.dirichlet);
    EXPECT_NE(std::count(a.dirichlet.begin(), a.dirichlet.end(), true), 0);
    for (int k = 0; k < 3; ++k) EXPECT_EQ(a.u[static_cast<std::size_t>(k)], b.u[static_cast<std::size_t>(k)]);
  }
}

// The PCG's dense matrix product (ViscosityOptions::dense_product: per stressed cell and
// per row stencils looked up once per build) is the grid path's product term for term:
// against it, the same iterations, residual and velocities, bitwise, for both
// preconditioners, on the case the skip test uses (a ball on a floor: Dirichlet faces,
// wall edges with theta < 1, free-surface faces; and a sheet: cells without stress beside
// unknown faces) with random velocities.
TEST(ViscositySolve, DenseProductIsBitwiseTheGridProduct) {
  auto run = [](bool dense, ViscosityPreconditioner pre, int threads) {
    tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(threads));
    SolidSet walls;
    walls.walls = {true, Eigen::Vector3d(-1, -1, -0.31), Eigen::Vector3d(1, 1, 1)};
    Grid g({-12, -12, -12}, {12, 12, 12}, 0.025,
           [](const Eigen::Vector3d& x) {
             const double sheet = std::abs(x.z() - 0.2) - 0.0275;
             return std::min(ball(x, Eigen::Vector3d(0, 0, -0.1), 0.2), sheet);
           },
           &walls);
    g.randomize_velocity(7);
    for (auto& a : g.u_solid)
      for (float& v : a) v = v == 0 ? 0.0f : 0.3f;  // a moving wall: Dirichlet terms in b
    ViscositySystem s;
    ViscosityOptions o;
    o.preconditioner = pre;
    o.dense_product = dense;
    const ViscosityResult r =
        solve_viscosity(g.topo, {g.h, 0.01, 1000.0, 5.0, {}}, g.phi, g.fraction, g.u_solid, g.u, o, s, threads > 1);
    return std::make_pair(r, g.u);
  };
  for (ViscosityPreconditioner pre : {ViscosityPreconditioner::kJacobi, ViscosityPreconditioner::kMultigrid}) {
    const auto a = run(true, pre, 2), b = run(false, pre, 2), c = run(true, pre, 1);
    EXPECT_GT(a.first.unknowns, 1000u);
    EXPECT_GT(a.first.iterations, 5);
    EXPECT_EQ(a.first.iterations, b.first.iterations);
    EXPECT_EQ(a.first.residual, b.first.residual);
    EXPECT_EQ(a.first.iterations, c.first.iterations);
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(a.second[static_cast<std::size_t>(k)], b.second[static_cast<std::size_t>(k)]);
      EXPECT_EQ(a.second[static_cast<std::size_t>(k)], c.second[static_cast<std::size_t>(k)]);
    }
  }
}

// Warm start (ViscosityOptions::warm_start): the same substep solved twice on one
// workspace (a ball on a floor, a smooth swirl, mu 5 Pa s, dt 0.01 s, Jacobi: stiffness
// 0.16). The second starts from u* plus the first's viscous change, i.e. from the first's
// solution (stored in float: 1e-7 relative), so it stops within one iteration where the
// cold start needs several; a wrong block mapping or scale would start it elsewhere.
// Both solutions agree to what the tolerance allows (relative residual 1e-6 on a system
// at least as well conditioned as its mass: 1e-4 of the field's maximum). The gain in a
// pour is smaller (the next substep's change is close, not equal): on the paper cup mu 0.5
// the median viscosity iterations per step fell from 24 to 20 over 650 steps.
TEST(ViscositySolve, WarmStartFromTheSameSubstepStopsAtOnce) {
  SolidSet walls;
  walls.walls = {true, Eigen::Vector3d(-1, -1, -0.31), Eigen::Vector3d(1, 1, 1)};
  Grid g({-10, -10, -10}, {10, 10, 10}, 0.025,
         [](const Eigen::Vector3d& x) { return ball(x, Eigen::Vector3d(0, 0, -0.1), 0.2); }, &walls);
  for (std::size_t c = 0; c < g.u[0].size(); ++c) {  // a smooth swirl about z with shear in z
    const Eigen::Vector3d x = g.centre(c);
    g.u[0][c] = static_cast<float>(-x.y() * 5 + std::sin(10 * x.z()));
    g.u[1][c] = static_cast<float>(x.x() * 5);
    g.u[2][c] = static_cast<float>(std::cos(8 * x.x()) * 0.5);
  }
  ViscosityOptions o;
  o.preconditioner = ViscosityPreconditioner::kJacobi;
  o.warm_start = true;
  ViscositySystem ws;
  const ViscosityParams prm{g.h, 0.01, 1000.0, 5.0, {}};
  FaceArrays u_cold = g.u, u_warm = g.u;
  const ViscosityResult rc = solve_viscosity(g.topo, prm, g.phi, g.fraction, g.u_solid, u_cold, o, ws);
  const ViscosityResult rw = solve_viscosity(g.topo, prm, g.phi, g.fraction, g.u_solid, u_warm, o, ws);
  std::printf("cold %d iterations (residual %.2g), warm %d (%.2g)\n", rc.iterations, rc.residual, rw.iterations,
              rw.residual);
  EXPECT_GE(rc.iterations, 4);
  EXPECT_LE(rw.iterations, 1);
  EXPECT_LE(rw.residual, o.tolerance);
  double umax = 0, dmax = 0;
  for (int a = 0; a < 3; ++a)
    for (std::size_t i = 0; i < u_cold[static_cast<std::size_t>(a)].size(); ++i) {
      umax = std::max(umax, std::abs(static_cast<double>(u_cold[static_cast<std::size_t>(a)][i])));
      dmax = std::max(dmax, std::abs(static_cast<double>(u_warm[static_cast<std::size_t>(a)][i]) -
                                     u_cold[static_cast<std::size_t>(a)][i]));
    }
  EXPECT_GT(umax, 0.5);
  EXPECT_LE(dmax, 1e-4 * umax);
}

// Bounded iterations (the solver property): a ball of liquid resting on a floor
// with a random velocity field (every frequency present: the hardest right-hand side),
// dt = 1/60 s, tolerance 1e-6, at mu from water to 50 Pa s and voxel 0.05 / 0.025 /
// 0.0125 m, i.e. stiffness 2 mu dt / (rho h^2) from 1e-5 to 10. With the default
// preconditioner (Jacobi below stiffness 2, multigrid on A's block diagonal above) the
// iteration count stays under a fixed bound: measured at most 30 (table printed; the
// multigrid's count grows like stiffness^0.2 through near-rigid free-surface modes, the
// cross shear it leaves out), bound 35. Control: Jacobi-PCG at the stiffest case needs
// more than the bound (measured 74), so the test would notice a lost preconditioner.
TEST(ViscositySolve, IterationsStayBoundedAcrossViscosityAndResolution) {
  constexpr int kBound = 35;
  auto solve = [](double h, double mu, ViscosityPreconditioner pre) {
    SolidSet walls;
    walls.walls = {true, Eigen::Vector3d(-1, -1, -0.2), Eigen::Vector3d(1, 1, 1)};
    const int n = static_cast<int>(std::lround(0.25 / h));
    Grid g({-n, -n, -n}, {n, n, n}, h, [](const Eigen::Vector3d& x) { return ball(x, Eigen::Vector3d(0, 0, -0.02), 0.18); },
           &walls);
    g.randomize_velocity(5);
    ViscosityOptions o;
    o.preconditioner = pre;
    ViscositySystem s;
    return solve_viscosity(g.topo, {h, 1.0 / 60, 1000.0, mu, {}}, g.phi, g.fraction, g.u_solid, g.u, o, s);
  };
  for (double h : {0.05, 0.025, 0.0125})
    for (double mu : {0.001, 0.01, 0.5, 5.0, 50.0}) {
      const ViscosityResult r = solve(h, mu, ViscosityPreconditioner::kAuto);
      std::printf("h %.4f mu %6.3f: stiffness %9.2e, %2d iterations (%d levels), residual %.1e, %zu unknowns\n", h,
                  mu, r.stiffness, r.iterations, r.levels, r.residual, r.unknowns);
      EXPECT_LE(r.iterations, kBound) << "h " << h << " mu " << mu;
      EXPECT_LE(r.residual, 1e-6) << "h " << h << " mu " << mu;
    }
  const ViscosityResult jacobi = solve(0.0125, 50.0, ViscosityPreconditioner::kJacobi);
  std::printf("control, Jacobi at h 0.0125 mu 50: %d iterations\n", jacobi.iterations);
  EXPECT_GT(jacobi.iterations, kBound);
}

// Unconditional stability at the kernel level: mu = 50 Pa s, dt = 0.01 s, 20 repeated
// solves of a random field with solids at rest: the kinetic energy never grows (tolerance
// 1e-9 relative per step, the solve's residual bound 1e-10 times the condition margin).
TEST(ViscositySolve, HighViscosityIsStable) {
  SolidSet walls;
  walls.walls = {true, Eigen::Vector3d(-1, -1, -0.2), Eigen::Vector3d(1, 1, 1)};
  Grid g({-6, -6, -6}, {6, 6, 6}, 0.05, [](const Eigen::Vector3d& x) { return ball(x, Eigen::Vector3d(0, 0, -0.05), 0.2); },
         &walls);
  g.randomize_velocity(2);
  ViscositySystem s;
  ViscosityOptions o;
  o.tolerance = 1e-10;
  double last = -1;
  for (int i = 0; i < 20; ++i) {
    solve_viscosity(g.topo, {g.h, 0.01, 1000.0, 50.0, {}}, g.phi, g.fraction, g.u_solid, g.u, o, s);
    double e = 0;
    for (std::size_t r = 0; r < s.unknowns(); ++r) {
      const double v = g.u[static_cast<std::size_t>(s.row_axis(r))][s.row_cell(r)];
      e += s.mass()[r] * v * v;
    }
    if (last >= 0) {
      EXPECT_LE(e, last * (1 + 1e-9)) << i;
    }
    last = e;
  }
}

// Momentum: with no solids the solve conserves linear and angular momentum exactly in its
// mass measure (sum m_f e_a,f u_f for translations and rotations: both are in the null
// space of the symmetric K, so r^T M u** = r^T (M + K) u** = r^T M u*), here for a
// spinning ball with random noise on top. Tolerance 1e-8 of the momentum's scale: the
// solve's residual (1e-10) times the velocities' magnitude, plus float storage (1e-7
// relative per face, averaging out over ~10^4 faces).
TEST(ViscositySolve, SolveConservesLinearAndAngularMomentum) {
  Grid g({-6, -6, -6}, {6, 6, 6}, 0.05, [](const Eigen::Vector3d& x) { return ball(x, Eigen::Vector3d(0.01, 0, 0), 0.23); });
  const Eigen::Vector3d w(0.2, -1.0, 2.0), c(0.01, 0, 0);
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> d(-0.3, 0.3);
  for (int a = 0; a < 3; ++a)
    for (std::size_t i = 0; i < g.topo.num_cells(); ++i)
      g.u[static_cast<std::size_t>(a)][i] = static_cast<float>(w.cross(g.face(a, i) - c)[a] + d(rng));
  ViscositySystem s;
  ViscosityParams p{g.h, 0.01, 1000.0, 5.0, {}};
  s.build(g.topo, p, g.phi, g.fraction, {});
  // Momentum measures: translation along each axis and rotation about each axis (about c).
  auto moments = [&] {
    std::array<double, 6> m{};
    for (std::size_t r = 0; r < s.unknowns(); ++r) {
      const int a = s.row_axis(r);
      const double v = s.mass()[r] * g.u[static_cast<std::size_t>(a)][s.row_cell(r)];
      const Eigen::Vector3d x = g.face(a, s.row_cell(r)) - c;
      m[static_cast<std::size_t>(a)] += v;
      for (int k = 0; k < 3; ++k) m[3 + static_cast<std::size_t>(k)] += Eigen::Vector3d::Unit(k).cross(x)[a] * v;
    }
    return m;
  };
  const auto m0 = moments();
  ViscosityOptions o;
  o.tolerance = 1e-10;
  const ViscosityResult r = solve_viscosity(g.topo, p, g.phi, g.fraction, g.u_solid, g.u, o, s);
  EXPECT_GT(r.iterations, 2);
  const auto m1 = moments();
  double scale = 0;
  for (std::size_t r2 = 0; r2 < s.unknowns(); ++r2) scale += s.mass()[r2];
  scale *= w.norm() * 0.23;
  for (int k = 0; k < 6; ++k) EXPECT_NEAR(m1[static_cast<std::size_t>(k)], m0[static_cast<std::size_t>(k)], 1e-8 * scale) << k;

  // Masses from particle weights (the engine's measure): weights 8 +- 2 on every face; the
  // measured full weight is their mean deep in the liquid (~8), and the same conservation
  // holds in the weight measure.
  FaceArrays weight;
  std::uniform_real_distribution<float> dw(6.0f, 10.0f);
  for (auto& a : weight) {
    a.resize(g.topo.num_cells());
    for (float& x : a) x = dw(rng);
  }
  p.weight = &weight;
  s.build(g.topo, p, g.phi, g.fraction, {});
  const std::size_t probe = s.unknowns() / 2;
  const double w_probe = weight[static_cast<std::size_t>(s.row_axis(probe))][s.row_cell(probe)];
  EXPECT_NEAR(s.mass()[probe] * 8.0 / w_probe, 1.0, 0.05);  // full weight within 5% of the mean 8
  const auto w0 = moments();
  solve_viscosity(g.topo, p, g.phi, g.fraction, g.u_solid, g.u, o, s);
  const auto w1 = moments();
  for (int k = 0; k < 6; ++k) EXPECT_NEAR(w1[static_cast<std::size_t>(k)], w0[static_cast<std::size_t>(k)], 1e-8 * scale) << k;
}

// Per-particle viscosity reaches the cells as the mean over each cell's 27-neighbourhood:
// a liquid that is honey (mu 5) for x < 0 and water (1e-3) for x >= 0 gives 5 deep on
// one side, 1e-3 on the other, the default where no particle is near, and a value in
// between at the interface (exact means of float inputs: tolerance 1e-6 relative).
TEST(ViscositySolve, ParticleViscosityToCells) {
  const double h = 0.1;
  std::vector<Vec3f> pos, vel;
  for (int i = -4; i < 4; ++i)
    for (int j = 0; j < 2; ++j)
      for (int k = 0; k < 2; ++k) pos.push_back({static_cast<float>((i + 0.5) * h), static_cast<float>((j + 0.5) * h), static_cast<float>((k + 0.5) * h)});
  vel.assign(pos.size(), Vec3f{});
  std::vector<Int3> cells;
  particle_cells(h, pos, cells);
  SparseTopology topo;
  topo.rebuild(cells, 2);
  ParticleBins bins;
  bin_particles(topo, h, pos, vel, bins);
  std::vector<float> mu_p;
  for (const Vec3f& x : pos) mu_p.push_back(x.x < 0 ? 5.0f : 1e-3f);
  std::vector<float> mu;
  cell_viscosity_from_particles(topo, bins, mu_p, 0.25f, mu);
  auto at = [&](int i, int j, int k) { return mu[static_cast<std::size_t>(topo.cell_index({i, j, k}, -1))]; };
  EXPECT_NEAR(at(-3, 0, 0), 5.0f, 5e-6);
  EXPECT_NEAR(at(2, 1, 1), 1e-3f, 1e-9);
  EXPECT_EQ(at(0, 5, 0), 0.25f);  // no particle within one cell
  EXPECT_NEAR(at(0, 0, 0), (5.0 * 4 + 1e-3 * 8) / 12, 1e-5);  // 4 honey, 8 water neighbours
}
