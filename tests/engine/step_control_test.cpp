// Substepping and error recovery of the simulator (issue 3): the CFL limit includes the
// solids' surface speed, and a simulator stays usable after a step throws.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "engine/simulator.h"
#include "kernels/error.h"
#include "kernels/level_set.h"
#include "kernels/seed.h"
#include "kernels/solids.h"

using namespace decant;
using namespace decant::engine;
using kernels::Vec3f;

namespace {

kernels::Pose at(const Eigen::Vector3d& t) {
  kernels::Pose p;
  p.translation = t;
  return p;
}

// A paddle (a slab 3 voxels thick across the whole channel, beyond its walls in y and z)
// that moves +x at `speed` into a block of liquid at rest in a channel 1 x 0.2 x 0.4 m.
struct Paddle {
  static constexpr double h = 0.02, half = 1.5 * h, x0 = 0.25;
  std::shared_ptr<FluidModel> model = std::make_shared<FluidModel>();
  FluidState state;
  explicit Paddle(double speed, int steps) {
    model->voxel_size = h;
    model->step_dt = 1.0 / 60.0;
    model->flip_ratio = 0.0;  // PIC: the test is about the solid's motion, not the transfer
    model->domain = Eigen::AlignedBox3d(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1.0, 0.2, 0.4));
    SolidModel s;
    s.name = "paddle";
    const Eigen::Vector3d lo(-half, -0.1, -0.1), hi(half, 0.3, 0.5);
    s.level_set = kernels::LevelSet::from_function([&](const Eigen::Vector3d& x) { return kernels::sdf::box(x, lo, hi); },
                                                   lo, hi, h / 2);
    s.poses.clear();
    for (int i = 0; i <= steps; ++i) s.poses.push_back(at(Eigen::Vector3d(x0 + speed * model->step_dt * i, 0, 0)));
    model->solids.push_back(s);
    const Eigen::Vector3d a(0.35, 0, 0), b(0.75, 0.2, 0.16);
    state = make_state(*model, kernels::seed_particles([&](const Eigen::Vector3d& x) { return kernels::sdf::box(x, a, b); },
                                                       Eigen::AlignedBox3d(a, b), h));
  }
};

}  // namespace

// kernels::max_surface_speed bounds the material speed over the band: |v| + |w| r_max.
// A pure translation gives |v| exactly; a rotation about the solid's origin gives |w| times
// the farthest band corner (exact up to rounding: tolerance 1e-12 relative).
TEST(MaxSurfaceSpeed, TranslationAndRotation) {
  auto ls = kernels::LevelSet::from_function(
      [](const Eigen::Vector3d& x) { return kernels::sdf::box(x, Eigen::Vector3d(-0.1, -0.1, -0.1), Eigen::Vector3d(0.1, 0.1, 0.1)); },
      Eigen::Vector3d(-0.1, -0.1, -0.1), Eigen::Vector3d(0.1, 0.1, 0.1), 0.01);
  kernels::RigidMotion m;
  m.dt = 0.5;
  m.end.translation = Eigen::Vector3d(0.3, 0.4, 0);  // 1 m/s
  EXPECT_NEAR(kernels::max_surface_speed(*ls, m), 1.0, 1e-12);
  kernels::RigidMotion r;
  r.dt = 1.0;
  r.end.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ()));  // 0.5 rad/s
  const Eigen::AlignedBox3d& b = ls->bounds();
  const double rmax = std::max(b.min().norm(), b.max().norm());
  EXPECT_NEAR(kernels::max_surface_speed(*ls, r), 0.5 * rmax, 1e-12 * rmax);
  EXPECT_GT(rmax, 0.1 * std::sqrt(3.0));  // the band reaches beyond the surface
}

// A paddle moving at 6 m/s (5 voxels per 1/60 s step) into liquid at rest: the particles
// are at rest, so only the solid's speed can split the step. With the solid in the CFL
// limit every substep moves the paddle at most 2 voxels (3 substeps per step), the
// pressure sees it arrive and pushes the liquid ahead. Bounds: every particle stays in
// front of the paddle's face (paddle frame x > half thickness - 0.1 voxel, the push-out
// margin) and none is lost. Before the fix one substep moved the paddle 5 voxels, past
// its own thickness (3 voxels), and it left the liquid it swept over behind it.
TEST(SceneCfl, FastPaddleDoesNotPassTheLiquid) {
  const double speed = 6.0;
  const int steps = 4;  // the paddle moves 0.4 m: to x = 0.65, through most of the block
  Paddle p(speed, steps);
  const std::size_t n = p.state.num_particles();
  Simulator sim(p.model, std::move(p.state));
  double worst = 1;
  for (int i = 0; i < steps; ++i) {
    const StepStats& st = sim.step();
    EXPECT_NEAR(st.max_solid_speed, speed, 1e-9 * speed);
    EXPECT_GE(st.substeps, 3) << "step " << i;  // 5 voxels at <= 2 per substep
    const double face = sim.state().solid_pose[0].translation.x() + Paddle::half;
    for (const Vec3f& x : sim.state().position) worst = std::min(worst, (x.x - face) / Paddle::h);
    ASSERT_EQ(sim.state().num_particles(), n);
  }
  EXPECT_GT(worst, -0.1) << "a particle is behind the paddle's face by " << -worst << " voxels";
}

// A pose that would move a solid farther in one step than max_substeps substeps allow is
// refused before anything moves, with the solid's name and speed; the simulator stays
// usable: the next step with a sensible pose runs, and gives the same particles as a
// simulator that never saw the bad pose (bitwise: the failed step changed nothing).
TEST(SimulatorErrors, TooFastSolidIsRefusedAndTheSimulatorRecovers) {
  Paddle a(1.0, 3), b(1.0, 3);
  Simulator sa(a.model, std::move(a.state)), sb(b.model, std::move(b.state));
  sa.step();
  sb.step();
  sa.set_solid_pose(0, at(Eigen::Vector3d(500.0, 0, 0)));
  try {
    sa.step();
    FAIL() << "expected an error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("paddle"), std::string::npos) << m;
    EXPECT_NE(m.find("substeps"), std::string::npos) << m;
  }
  EXPECT_EQ(sa.state().step, 1);
  sa.set_solid_pose(0, at(Eigen::Vector3d(Paddle::x0 + 2.0 / 60.0, 0, 0)));
  sa.step();
  sb.step();
  EXPECT_EQ(sa.state().step, 2);
  EXPECT_TRUE(sa.state().position == sb.state().position);
  EXPECT_TRUE(sa.state().velocity == sb.state().velocity);
}

// A non-finite pose is refused at set_solid_pose, naming the solid.
TEST(SimulatorErrors, NonFinitePoseIsRefused) {
  Paddle a(1.0, 1);
  Simulator sim(a.model, std::move(a.state));
  EXPECT_THROW(sim.set_solid_pose(0, at(Eigen::Vector3d(std::nan(""), 0, 0))), Error);
}

// An error inside the graph (a NaN velocity: the P2G node, which runs beside the solid
// fractions and the level set) leaves the graph reset: the next step reports the same
// error again (it neither hangs nor runs a node before its inputs, nor silently passes).
TEST(SimulatorErrors, GraphErrorRepeatsOnTheNextStep) {
  Paddle a(1.0, 3);
  a.state.velocity[7].z = std::numeric_limits<float>::quiet_NaN();
  Simulator sim(a.model, std::move(a.state));
  for (int k = 0; k < 3; ++k) {
    try {
      sim.step();
      FAIL() << "expected an error on attempt " << k;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("particles to grid"), std::string::npos) << e.what();
    }
    EXPECT_EQ(sim.state().step, 0);
  }
}

namespace {

// A 10 x 10 x 10-voxel block of liquid in free space (no gravity, no solids, no walls) at
// voxel 0.02 m, step 0.01 s, CFL 2 voxels (0.04 m per substep): 8,000 particles moving at
// `v` along x, and `noisy` of them at v + 5 m/s.
std::pair<std::shared_ptr<FluidModel>, FluidState> drifting_block(double v, int noisy) {
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = 0.02;
  model->step_dt = 0.01;
  model->cfl = 2.0;
  model->gravity = Eigen::Vector3d::Zero();
  model->flip_ratio = 1.0;  // FLIP: the particles keep their noise; the grid averages it out
  const Eigen::Vector3d a(0.1, 0.1, 0.1), b(0.3, 0.3, 0.3);
  kernels::SeedOptions so;
  so.jitter = 0;
  FluidState s = make_state(*model, kernels::seed_particles([&](const Eigen::Vector3d& x) { return kernels::sdf::box(x, a, b); },
                                                           Eigen::AlignedBox3d(a, b), model->voxel_size, so));
  for (Vec3f& u : s.velocity) u = {static_cast<float>(v), 0.0f, 0.0f};
  // Up to 27: the particles nearest a 3 x 3 x 3 lattice 2.5-10 voxels from the faces;
  // more: every (n / noisy)-th particle.
  for (int k = 0; k < noisy && noisy > 27; ++k) s.velocity[static_cast<std::size_t>(k) * (s.position.size() / noisy)].x += 5.0f;
  for (int k = 0; k < noisy && noisy <= 27; ++k) {
    const Eigen::Vector3d c = a + Eigen::Vector3d(0.05 + 0.03 * (k % 3), 0.05 + 0.03 * ((k / 3) % 3), 0.05 + 0.09 * (k / 9));
    std::size_t best = 0;
    for (std::size_t i = 0; i < s.position.size(); ++i)
      if ((Eigen::Vector3d(s.position[i].x, s.position[i].y, s.position[i].z) - c).norm() <
          (Eigen::Vector3d(s.position[best].x, s.position[best].y, s.position[best].z) - c).norm())
        best = i;
    s.velocity[best].x += 5.0f;
  }
  return {model, std::move(s)};
}

}  // namespace

// Known answer: a block moving uniformly at v needs ceil(v T / (cfl h)) substeps per step
// (the split's largest substep moves exactly cfl voxels), here v = 9.6 m/s: 2.4 -> 3, and
// no particle moves more than cfl voxels (1e-4 for float positions).
TEST(SceneCfl, UniformBlockNeedsCeilOfItsCourantNumber) {
  auto [model, state] = drifting_block(9.6, 0);
  ASSERT_EQ(state.num_particles(), 8000u);
  Simulator sim(model, std::move(state));
  for (int i = 0; i < 3; ++i) {
    const StepStats& st = sim.step();
    EXPECT_EQ(st.substeps, 3) << "step " << i;
    EXPECT_NEAR(st.cfl_speed, 9.6, 1e-4) << "step " << i;
    EXPECT_LE(st.max_cfl, 2.0 * (1 + 1e-4)) << "step " << i;
  }
}

// The split bounds what the liquid does, not its fastest particle: 7 of the 8,000
// particles (below the 0.1% set aside) carry 5 m/s of FLIP noise on top of the block's 1
// m/s, so the fastest (6 m/s: 1.5 cfl per step) would split every step in two. Each
// shares its faces with ~8 particles' weight, so P2G and the projection leave the grid
// near 1 m/s: the steps run in one substep, and what advection does stays within cfl
// voxels (no overrun), while the noisy particles keep their speed (FLIP).
TEST(SceneCfl, ParticleNoiseTheGridAveragesOutDoesNotSplitTheStep) {
  auto [model, state] = drifting_block(1.0, 7);
  Simulator sim(model, std::move(state));
  for (int i = 0; i < 4; ++i) {
    const StepStats& st = sim.step();
    EXPECT_GT(st.max_speed, 5.0) << "step " << i;  // the particles keep their noise (FLIP)
    EXPECT_LT(st.cfl_speed, 1.5) << "step " << i;
    EXPECT_EQ(st.substeps, 1) << "step " << i;
    EXPECT_EQ(st.cfl_overruns, 0u) << "step " << i;
    EXPECT_LE(st.max_cfl, 2.0) << "step " << i;
  }
}

// ... but a fast part of the liquid that is more than the 0.1% set aside splits the step:
// the same block with 80 noisy particles (1%) runs two substeps.
TEST(SceneCfl, AFastPartOfTheLiquidSplitsTheStep) {
  auto [model, state] = drifting_block(1.0, 80);
  Simulator sim(model, std::move(state));
  const StepStats& st = sim.step();
  EXPECT_GT(st.cfl_speed, 5.9);  // the last substep's (the first's is 6.0 m/s)
  EXPECT_EQ(st.substeps, 2);
}
