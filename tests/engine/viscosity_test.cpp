// Scene tests of the viscosity slot (engine/viscosity.cpp -> kernels/viscosity_solve.h)
// in the whole step: FLIP, pressure and the viscous solve together. Each states its
// tolerance and why. Analytic checks of the operator itself are in
// tests/kernels/viscosity_solve_test.cpp.
#include "engine/viscosity.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <utility>

#include "engine/simulator.h"
#include "kernels/level_set.h"
#include "kernels/seed.h"

using namespace decant;
using namespace decant::engine;
using kernels::Vec3f;

namespace {

std::vector<Vec3f> seed(const std::function<double(const Eigen::Vector3d&)>& sdf, const Eigen::AlignedBox3d& b,
                        double h) {
  return kernels::seed_particles(sdf, b, h);
}

Eigen::Vector3d v3(const Vec3f& v) { return {v.x, v.y, v.z}; }

double kinetic_energy(const FluidState& s) {
  double e = 0;
  for (const Vec3f& v : s.velocity) e += 0.5 * kernels::dot(v, v);
  return e;
}

Eigen::Vector3d angular_momentum(const FluidState& s) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const Vec3f& x : s.position) c += v3(x);
  c /= static_cast<double>(s.position.size());
  Eigen::Vector3d L = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < s.position.size(); ++i) L += (v3(s.position[i]) - c).cross(v3(s.velocity[i]));
  return L;
}

// q-quantile of f over the particles.
double quantile(const FluidState& s, double q, const std::function<double(const Vec3f&)>& f) {
  std::vector<double> v;
  v.reserve(s.position.size());
  for (const Vec3f& x : s.position) v.push_back(f(x));
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<long>(k), v.end());
  return v[k];
}

}  // namespace

namespace {

// A ball of liquid (radius 0.2 m, ~4k particles at h = 0.04 m) spinning rigidly at
// 2 rad/s about z in zero gravity and open space. Returns L_z(1 s) / L_z(0).
double spinning_ball(double mu, double h) {
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = h;
  model->gravity = Eigen::Vector3d::Zero();
  model->viscosity = mu;
  const Eigen::Vector3d c(0.0, 0.0, 0.0), w(0, 0, 2.0);
  const double R = 0.2;
  auto pos = seed([&](const Eigen::Vector3d& x) { return (x - c).norm() - R; },
                  Eigen::AlignedBox3d(c - Eigen::Vector3d::Constant(R), c + Eigen::Vector3d::Constant(R)), h);
  std::vector<Vec3f> vel;
  for (const Vec3f& x : pos) {
    const Eigen::Vector3d v = w.cross(v3(x) - c);
    vel.push_back({static_cast<float>(v.x()), static_cast<float>(v.y()), static_cast<float>(v.z())});
  }
  Simulator sim(model, make_state(*model, std::move(pos), std::move(vel)));
  const double L0 = angular_momentum(sim.state()).z();
  for (int i = 0; i < 100; ++i) sim.step();
  return angular_momentum(sim.state()).z() / L0;
}

}  // namespace

// Rigid rotation has no viscous stress, so mu = 0.5 Pa s must not brake the spinning
// ball beyond what the inviscid engine loses (FLIP/PIC transfers: 8% in 1 s at this
// coarse h = 0.04 m). Bound: the viscous ball keeps >= 95% of the inviscid ball's angular
// momentum (measured 98.8%; a per-component Laplacian with a free surface, or a wrong
// strain, brakes the rim's shear layer every step and loses far more).
TEST(SceneViscosity, RotationIsNotBrakedByViscosity) {
  const double inviscid = spinning_ball(0.0, 0.04), viscous = spinning_ball(0.5, 0.04);
  std::printf("rotation, h 0.04: L(1 s)/L(0) inviscid %.4f, mu 0.5 %.4f\n", inviscid, viscous);
  EXPECT_GE(viscous / inviscid, 0.95);
}

// The bound: >= 95% of the angular momentum after 1 s at mu = 0.5 Pa s, absolute
// (FLIP's own loss included), at h = 0.016 m (measured 0.977; at h = 0.02 an earlier engine gave 0.946, FLIP alone losing 3.3%). Slow: ~65k particles for 100 steps.
TEST(SlowViscosity, RigidRotationKeepsAngularMomentum) {
  const double viscous = spinning_ball(0.5, 0.016);
  std::printf("rotation, h 0.016: L(1 s)/L(0) mu 0.5 %.4f\n", viscous);
  EXPECT_GE(viscous, 0.95);
}

namespace {

// A column [0, 0.2] x [0, 0.2] x [0, 0.4] m collapsing in a box 1.2 x 0.2 x 0.6 m
// (quasi-2-D: one column of cells in y would be degenerate, 10 are used), h = 0.02 m.
// Returns the front position (99th percentile of x) after `steps` steps of 0.01 s.
double column_front(double mu, int steps) {
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = 0.02;
  model->viscosity = mu;
  model->domain = Eigen::AlignedBox3d(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1.2, 0.2, 0.6));
  const Eigen::Vector3d lo(0, 0, 0), hi(0.2, 0.2, 0.4);
  auto pos = seed([&](const Eigen::Vector3d& x) { return kernels::sdf::box(x, lo, hi); }, Eigen::AlignedBox3d(lo, hi),
                  model->voxel_size);
  Simulator sim(model, make_state(*model, std::move(pos)));
  for (int i = 0; i < steps; ++i) sim.step();
  return quantile(sim.state(), 0.99, [](const Vec3f& x) { return static_cast<double>(x.x); });
}

}  // namespace

// A viscous column (mu = 0.5 Pa s) collapses measurably slower than water (mu = 0.001)
// under the same set-up: after 0.4 s its front has run at least 5% less far (measured
// 12%: 0.93 m against 1.06 m; 5% is 3 voxels, above the one-voxel jitter of a percentile).
TEST(SceneViscosity, ViscousColumnCollapsesSlowerThanWater) {
  const double water = column_front(0.001, 40), viscous = column_front(0.5, 40);
  std::printf("column front after 0.4 s: water %.3f m, mu 0.5: %.3f m\n", water, viscous);
  EXPECT_LT(viscous, 0.95 * water);
}

namespace {

struct Deposit {
  double spread = 0;  // 90th percentile of the horizontal distance from the stream's axis, m
};

// A stream (a cylinder of radius 0.05 m and length 0.4 m, falling at 1 m/s from 0.3 m)
// lands on the floor of a box 0.8 x 0.8 x 0.8 m; h = 0.02 m, ~3k particles, 0.6 s.
Deposit stream_on_plate(double mu) {
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = 0.02;
  model->viscosity = mu;
  model->domain = Eigen::AlignedBox3d(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.8, 0.8, 0.8));
  const double r = 0.05, z0 = 0.3, z1 = 0.7;
  auto pos = seed(
      [&](const Eigen::Vector3d& x) {
        const double d = std::hypot(x.x() - 0.4, x.y() - 0.4) - r;
        return std::max(d, std::max(z0 - x.z(), x.z() - z1));
      },
      Eigen::AlignedBox3d(Eigen::Vector3d(0.4 - r, 0.4 - r, z0), Eigen::Vector3d(0.4 + r, 0.4 + r, z1)), 0.02);
  std::vector<Vec3f> vel(pos.size(), Vec3f{0, 0, -1});
  Simulator sim(model, make_state(*model, std::move(pos), std::move(vel)));
  for (int i = 0; i < 60; ++i) sim.step();
  Deposit d;
  d.spread = quantile(sim.state(), 0.9, [](const Vec3f& x) { return std::hypot(x.x - 0.4, x.y - 0.4); });
  return d;
}

}  // namespace

// A viscous stream piles up where it lands; water runs out into a sheet to the walls.
// After 0.6 s the deposit of a honey-like stream (mu = 5 Pa s) is at most 60% as wide as
// the water's (measured ~41%: 0.22 m against 0.53 m), and mu = 0.5 is no wider than
// water (measured 0.49 m: the stream's Reynolds number there is ~300, it still spreads).
// Widths are 90th percentiles of the distance from the axis; voxel 0.02 m.
TEST(SceneViscosity, ViscousStreamPilesUpOnAPlate) {
  const Deposit water = stream_on_plate(0.001), oil = stream_on_plate(0.5), honey = stream_on_plate(5.0);
  std::printf("stream deposit width: water %.3f m, mu 0.5 %.3f m, mu 5 %.3f m\n", water.spread, oil.spread,
              honey.spread);
  EXPECT_LT(honey.spread, 0.6 * water.spread);
  EXPECT_LE(oil.spread, water.spread);
  EXPECT_LT(honey.spread, oil.spread - 0.02);
}

// Unconditional stability: mu = 50 Pa s (100x the paper's honey) at the paper's step of
// 0.01 s, on a swirling cube of liquid in a closed box without gravity (no source of
// energy): the particles' kinetic energy never grows from one step to the next. Allowance
// 1e-3 relative per step: FLIP's grid-to-particle update is not an exact projection of
// the particle velocities (first-order transfer noise), the viscous solve itself is
// dissipative to its tolerance (kernel test).
TEST(SceneViscosity, HighViscosityAtLargeStepIsStable) {
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = 0.04;
  model->step_dt = 0.01;
  model->viscosity = 50.0;
  model->gravity = Eigen::Vector3d::Zero();
  model->domain = Eigen::AlignedBox3d(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.6, 0.6, 0.6));
  const Eigen::Vector3d lo(0.1, 0.1, 0.1), hi(0.5, 0.5, 0.5);
  auto pos = seed([&](const Eigen::Vector3d& x) { return kernels::sdf::box(x, lo, hi); }, Eigen::AlignedBox3d(lo, hi),
                  model->voxel_size);
  std::vector<Vec3f> vel;
  for (const Vec3f& x : pos)
    vel.push_back({2.0f * std::sin(10.0f * x.z), -2.0f * std::sin(10.0f * x.x), 1.0f * std::cos(10.0f * x.y)});
  Simulator sim(model, make_state(*model, std::move(pos), std::move(vel)));
  double e = kinetic_energy(sim.state()), worst = 0;
  const double e0 = e;
  int max_iterations = 0;
  for (int i = 0; i < 50; ++i) {
    const StepStats& st = sim.step();
    // The step reports the viscous solve: it ran (mu > 0), converged to the model's
    // tolerance (FluidModel::viscosity_tolerance), within a bounded iteration count
    // (stiffness 2 mu dt / (rho h^2) = 0.63, below kAuto's switch: Jacobi-PCG, measured
    // 28-33 per step at tolerance 1e-6, at most 25 at the default 1e-5; bound 40, the
    // kernel test's bounded-iterations property with room for FLIP's rougher fields).
    EXPECT_GT(st.viscosity_iterations, 0) << "step " << i;
    EXPECT_LE(st.viscosity_iterations, 40) << "step " << i;
    EXPECT_LE(st.viscosity_residual, model->viscosity_tolerance) << "step " << i;
    max_iterations = std::max(max_iterations, st.viscosity_iterations);
    const double e1 = kinetic_energy(sim.state());
    worst = std::max(worst, e1 / e - 1);
    EXPECT_LE(e1, e * (1 + 1e-3)) << "step " << i;
    e = e1;
  }
  std::printf("mu 50: kinetic energy %.3g -> %.3g, worst step growth %.2e, at most %d viscosity iterations\n", e0,
              e, worst, max_iterations);
  EXPECT_LT(e, 0.5 * e0);  // and it is dissipated, not just kept
}

namespace {

// A ball of liquid (radius 0.2 m, ~4k particles at h = 0.04 m) centred at the origin,
// moving at `drift` m/s along x with a shear u_x += 0.2 sin(pi z / 0.2) on top: the
// particles for make_state.
std::pair<std::vector<Vec3f>, std::vector<Vec3f>> sheared_ball(double h, float drift) {
  const double R = 0.2;
  auto pos = seed([&](const Eigen::Vector3d& x) { return x.norm() - R; },
                  Eigen::AlignedBox3d(Eigen::Vector3d::Constant(-R), Eigen::Vector3d::Constant(R)), h);
  std::vector<Vec3f> vel;
  for (const Vec3f& x : pos) vel.push_back({drift + 0.2f * std::sin(static_cast<float>(M_PI) * x.z / 0.2f), 0.0f, 0.0f});
  return {std::move(pos), std::move(vel)};
}

struct SplitRun {
  double dissipated = 0;  // share of the kinetic energy in the mean's frame lost in the step
  int substeps = 0;       // substeps of the step
  int solves = 0;         // viscosity solves in the step
};

// A ball of liquid (radius 0.2 m, h = 0.04 m, ~4k particles) in zero gravity and open
// space, translating at 1 m/s along x with a shear u_x += 0.2 sin(pi z / 0.2) on top, for
// one step of 0.01 s at mu = 200 Pa s (nu k^2 dt = 0.49 for the shear's wave number: one
// backward-Euler step and three of a third differ visibly there). `cfl` decides how the
// step splits: 100 voxels leaves it whole, 0.1 voxels splits it into 3 substeps (the
// translation alone moves 0.25 voxels per step).
SplitRun shear_ball(double cfl, bool once_per_step) {
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = 0.04;
  model->gravity = Eigen::Vector3d::Zero();
  model->viscosity = 200.0;
  model->cfl = cfl;
  model->viscosity_once_per_step = once_per_step;
  auto [pos, vel] = sheared_ball(model->voxel_size, 1.0f);
  Simulator sim(model, make_state(*model, std::move(pos), std::move(vel)));
  auto relative_energy = [&] {  // in the frame of the mean velocity: the shear's energy
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const Vec3f& v : sim.state().velocity) mean += v3(v);
    mean /= static_cast<double>(sim.state().velocity.size());
    double e = 0;
    for (const Vec3f& v : sim.state().velocity) e += 0.5 * (v3(v) - mean).squaredNorm();
    return e;
  };
  const double e0 = relative_energy();
  SplitRun r;
  const StepStats& st = sim.step();
  r.substeps = st.substeps;
  r.solves = st.viscosity_solves;
  r.dissipated = 1.0 - relative_energy() / e0;
  return r;
}

}  // namespace

// FluidModel::viscosity_once_per_step: the viscous step is the step's, whatever the CFL
// split. The same shear ball with a whole step and with the step split into >= 3
// substeps loses the same share of its shear energy to within 2% of that share (measured
// 0.3123 against 0.3124; what differs is only the advection's split, which moves the ball
// but does not shear it: 1.7% at mu 40, the most seen), with one solve per step. Solving
// in every substep instead (at the substep's dt) is backward Euler with a third of the
// step, which damps the shear more (measured 0.3389 at the default tolerance 1e-4,
// 0.3394 at 1e-5: 8.5% more): that run must differ from the whole step by more than twice
// the bound, or this test could not tell the two apart.
TEST(SceneViscosity, OncePerStepDissipatesTheSameWhateverTheSplit) {
  const SplitRun whole = shear_ball(100.0, true), once = shear_ball(0.1, true), every = shear_ball(0.1, false);
  std::printf("shear ball, mu 200: dissipated whole step %.4f (%d substep, %d solve), split once per step %.4f "
              "(%d substeps, %d solve), split every substep %.4f (%d solves)\n",
              whole.dissipated, whole.substeps, whole.solves, once.dissipated, once.substeps, once.solves,
              every.dissipated, every.solves);
  EXPECT_EQ(whole.substeps, 1);
  EXPECT_GE(once.substeps, 3);
  EXPECT_EQ(whole.solves, 1);
  EXPECT_EQ(once.solves, 1);
  EXPECT_EQ(every.solves, once.substeps);
  EXPECT_GT(whole.dissipated, 0.1);  // the shear is really damped
  EXPECT_NEAR(once.dissipated, whole.dissipated, 0.02 * whole.dissipated);
  EXPECT_GT(std::abs(every.dissipated - whole.dissipated), 0.04 * whole.dissipated);
}

namespace {

// A ball of liquid (radius 0.2 m, h = 0.04 m, ~4k particles) at rest in zero gravity and
// open space with a shear u_x = 0.2 sin(pi z / 0.2), at mu = 88 Pa s: the stiffness
// 2 mu dt / (rho h^2) = 1.1 of the paper cup at mu 0.5 Pa s and h = 2.97 mm (Jacobi-PCG,
// as there). Returns the share of the kinetic energy lost in `steps` steps at the viscous
// solve's tolerance `tol` and the most PCG iterations a step took.
std::pair<double, int> shear_decay(double tol, int steps) {
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = 0.04;
  model->gravity = Eigen::Vector3d::Zero();
  model->viscosity = 88.0;
  if (tol > 0) model->viscosity_tolerance = tol;
  auto [pos, vel] = sheared_ball(model->voxel_size, 0.0f);
  Simulator sim(model, make_state(*model, std::move(pos), std::move(vel)));
  const double e0 = kinetic_energy(sim.state());
  int iterations = 0;
  for (int i = 0; i < steps; ++i) iterations = std::max(iterations, sim.step().viscosity_iterations);
  return {1.0 - kinetic_energy(sim.state()) / e0, iterations};
}

}  // namespace

// FluidModel::viscosity_tolerance, the default, is converged for the physics: over 30
// steps the shear ball loses the same share of its energy as with a solve converged to
// 1e-9, to within 0.3% of that share (measured: 0.660171 at the default 1e-4 against
// 0.660515, 0.05%). The bound separates the default from a tolerance that is not: 1e-3
// loses 0.656158 (0.66% less), so the test fails if the default were raised to 1e-3; and
// the converged solve must take more iterations than the default (53 against 22), or the
// comparison would compare a solve with itself.
TEST(SceneViscosity, DefaultToleranceDissipatesAsAConvergedSolve) {
  const auto [def, def_it] = shear_decay(0, 30);
  const auto [conv, conv_it] = shear_decay(1e-9, 30);
  const auto [loose, loose_it] = shear_decay(1e-3, 30);
  std::printf("shear ball, mu 88, 30 steps: dissipated %.6f at the default tolerance (%d iterations at most), %.6f "
              "converged (1e-9, %d), %.6f at 1e-3 (%d)\n",
              def, def_it, conv, conv_it, loose, loose_it);
  EXPECT_GT(conv, 0.3);  // the shear is really damped
  EXPECT_GT(conv_it, def_it);
  EXPECT_NEAR(def, conv, 0.003 * conv);
  EXPECT_GT(std::abs(loose - conv), 0.003 * conv);  // the bound can tell a loose solve
}
