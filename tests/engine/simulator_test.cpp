// Scene-level tests of the liquid engine (issue 3). Each states its tolerance and why.
#include "engine/simulator.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <thread>

#include "engine/scenes.h"
#include "kernels/error.h"
#include "kernels/level_set.h"
#include "kernels/seed.h"
#include "kernels/solids.h"
#include "tests/engine/test_support.h"

using namespace decant;
using namespace decant::engine;
using kernels::Vec3f;
using test_support::seed_box;

namespace {

double max_speed(const FluidState& s) {
  double m = 0;
  for (const Vec3f& v : s.velocity) m = std::max(m, static_cast<double>(kernels::norm(v)));
  return m;
}

Eigen::Vector3d centre_of_mass(const FluidState& s) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const Vec3f& x : s.position) c += Eigen::Vector3d(x.x, x.y, x.z);
  return c / static_cast<double>(s.position.size());
}

// Solid distance of every particle at the state's current solid poses and walls.
double min_solid_distance(const FluidModel& m, const FluidState& s) {
  const kernels::SolidSet set = test_support::solids_at(m, s);
  double d = std::numeric_limits<double>::infinity();
  for (const Vec3f& x : s.position) d = std::min(d, test_support::solid_phi(set, x));
  return d;
}

}  // namespace

// Liquid at rest in a box stays at rest for 2 s: spurious currents are the classic FLIP
// failure. Bounds: max particle speed < 0.05 m/s (a particle moving that fast for a
// step of 0.01 s moves 1/50 of a voxel; the surface-wave speed sqrt(g depth) is 1.6 m/s),
// and the free surface stays flat: the top particles' heights change by less than half a
// voxel, the volume by less than 1%.
TEST(SceneHydrostatic, TankStaysAtRestForTwoSeconds) {
  const double h = 0.025;
  SceneSetup s = tank(h, Eigen::Vector3d(0.3, 0.3, 0.4), 0.25);
  Simulator sim(s.model, std::move(s.state));
  sim.step();
  const double v0 = liquid_volume(sim.model(), sim.state());
  float top0 = -1;
  for (const Vec3f& x : sim.state().position) top0 = std::max(top0, x.z);
  double worst = 0;
  for (int i = 1; i < 200; ++i) {
    sim.step();
    worst = std::max(worst, max_speed(sim.state()));
  }
  float top = -1, top_min = 1e9f;
  for (const Vec3f& x : sim.state().position) top = std::max(top, x.z);
  // Heights of the highest particle in each voxel column.
  std::map<std::pair<int, int>, float> col;
  for (const Vec3f& x : sim.state().position) {
    auto key = std::make_pair(static_cast<int>(x.x / h), static_cast<int>(x.y / h));
    col[key] = std::max(col[key], x.z);
  }
  for (auto& [k, z] : col) top_min = std::min(top_min, z);
  EXPECT_LT(worst, 0.05) << "max particle speed over 2 s";
  EXPECT_LT(std::abs(top - top0), 0.5 * h);
  EXPECT_LT(top - top_min, 0.5 * h) << "surface flatness: highest minus lowest column top";
  EXPECT_NEAR(liquid_volume(sim.model(), sim.state()), v0, 0.01 * v0);
  EXPECT_GT(min_solid_distance(sim.model(), sim.state()), -0.1 * h);
}

// Free fall in open space: the centre of mass follows z0 - g t^2 / 2 within 1% of the drop
// (a uniform acceleration is divergence-free: the pressure must stay zero).
TEST(SceneFreeFall, CentreOfMassFollowsBallistics) {
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = 0.02;
  FluidState st = make_state(*model, seed_box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.2, 0.2, 0.2), 0.02));
  Simulator sim(model, std::move(st));
  const Eigen::Vector3d c0 = centre_of_mass(sim.state());
  sim.run(50);
  const double t = 0.5, drop = 0.5 * 9.81 * t * t;
  const Eigen::Vector3d c = centre_of_mass(sim.state());
  EXPECT_NEAR(c0.z() - c.z(), drop, 0.01 * drop);
  EXPECT_NEAR(c.x(), c0.x(), 1e-3);
  EXPECT_GT(sim.state().stats.substeps, 1);  // 2.4 m/s at the end: CFL splits the 0.01 s step
}

// Open space vs a domain 1000x larger in volume: the liquid touches the same walls (a
// shared corner), so the active voxels are identical and the memory within 5%.
TEST(SceneSparse, MemoryFollowsParticlesNotTheBox) {
  auto run = [](double size) {
    auto model = std::make_shared<FluidModel>();
    model->voxel_size = 0.04;
    model->domain = Eigen::AlignedBox3d(Eigen::Vector3d::Zero(), Eigen::Vector3d::Constant(size));
    FluidState st = make_state(*model, seed_box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.4, 0.4, 0.3), 0.04));
    Simulator sim(model, std::move(st));
    sim.run(5);
    return std::make_pair(sim.state().stats.active_voxels, sim.state().memory_bytes());
  };
  const auto small = run(1.0), big = run(10.0);
  EXPECT_EQ(small.first, big.first);
  EXPECT_NEAR(static_cast<double>(big.second), static_cast<double>(small.second), 0.05 * static_cast<double>(small.second));
}

// Determinism: 1 thread and 2 threads give bitwise-identical particles after 1 s of a
// small dam break (gather transfers, fixed-order reductions, red-black smoothing).
TEST(SceneDeterminism, OneAndTwoThreadsBitwiseEqual) {
  auto run = [](int threads) {
    tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(threads));
    SceneSetup s = dam_break(0.1);
    s.model->step_dt = 0.02;
    Simulator sim(s.model, std::move(s.state));
    sim.run(50);
    return std::make_pair(sim.state().position, sim.state().velocity);
  };
  const auto a = run(1), b = run(2);
  ASSERT_EQ(a.first.size(), b.first.size());
  EXPECT_TRUE(a.first == b.first);
  EXPECT_TRUE(a.second == b.second);
}

// Frames reach a sink in order, once each, with the same ids; a slow sink makes steps
// wait only when it is more than max_frame_lag frames behind.
TEST(Frames, SinkSeesEveryFrameInOrder) {
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = 0.05;
  model->max_frame_lag = 2;
  FluidState st = make_state(*model, seed_box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.2, 0.2, 0.2), 0.05));
  const std::size_t n = st.num_particles();
  Simulator sim(model, std::move(st));
  std::vector<int> seen;
  std::atomic<int> max_lag{0};
  sim.add_frame_sink([&](const Frame& f) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    EXPECT_EQ(f.id.size(), n);
    EXPECT_EQ(f.id[3], 3u);
    seen.push_back(f.step);
    max_lag = std::max(max_lag.load(), sim.state().step - f.step);
  });
  sim.run(20);
  sim.flush();
  ASSERT_EQ(seen.size(), 20u);
  for (int i = 0; i < 20; ++i) EXPECT_EQ(seen[static_cast<std::size_t>(i)], i);
  EXPECT_LE(max_lag.load(), model->max_frame_lag + 2);
}

// A NaN stops the pass with an error naming the step and the kernel.
TEST(Errors, NonFiniteValueNamesStepAndKernel) {
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = 0.05;
  FluidState st = make_state(*model, seed_box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.2, 0.2, 0.2), 0.05));
  st.velocity[5].x = std::numeric_limits<float>::quiet_NaN();
  Simulator sim(model, std::move(st));
  try {
    sim.step();
    FAIL() << "expected an error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("step 0"), std::string::npos) << m;
    EXPECT_NE(m.find("particles to grid"), std::string::npos) << m;
  }
}
