// Moving containers and conservation (issue 3).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "engine/simulator.h"
#include "kernels/level_set.h"
#include "kernels/seed.h"
#include "kernels/solids.h"
#include "tests/engine/test_support.h"

using namespace decant;
using namespace decant::engine;
using kernels::Vec3f;

namespace {

kernels::Pose pose(double angle, const Eigen::Vector3d& axis, const Eigen::Vector3d& t) {
  kernels::Pose p;
  p.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(angle, axis.normalized()));
  p.translation = t;
  return p;
}

double solid_phi(const FluidModel& m, const FluidState& s, const Vec3f& x) {
  return test_support::solid_phi(test_support::solids_at(m, s), x);
}

}  // namespace

// A closed box (walls 2 voxels thick) two-thirds full, rotated by 90 degrees about a
// horizontal axis through its centre over 1 s: every particle stays inside the cavity
// (tolerance 0.1 voxel: the push-out margin) and none is inside the walls.
TEST(SceneMovingSolids, ClosedBoxRotated90KeepsEveryParticle) {
  const double h = 0.02;
  const Eigen::Vector3d lo(-0.15, -0.1, -0.15), hi(0.15, 0.1, 0.15);
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = h;
  SolidModel box;
  box.name = "closed box";
  box.level_set = kernels::LevelSet::from_function(
      [&](const Eigen::Vector3d& x) { return kernels::sdf::hollow_box(x, lo, hi, 2 * h); }, lo, hi, h / 2);
  const Eigen::Vector3d centre(0.5, 0.5, 0.5);
  box.poses.clear();  // poses[i] at the start of step i; past the end the last one holds
  for (int i = 0; i <= 100; ++i) box.poses.push_back(pose(M_PI / 2 * i / 100.0, Eigen::Vector3d::UnitY(), centre));
  model->solids.push_back(box);
  auto p = kernels::seed_particles(
      [&](const Eigen::Vector3d& x) { return kernels::sdf::box(x - centre, lo, Eigen::Vector3d(hi.x(), hi.y(), 0.05)); },
      Eigen::AlignedBox3d(centre + lo, centre + hi), h);
  Simulator sim(model, make_state(*model, std::move(p)));
  double worst_outside = -1, worst_wall = 1;
  for (int i = 0; i < 130; ++i) {
    sim.step();
    const kernels::Pose& ps = sim.state().solid_pose[0];
    for (const Vec3f& x : sim.state().position) {
      const Eigen::Vector3d l = ps.to_local(Eigen::Vector3d(x.x, x.y, x.z));
      worst_outside = std::max(worst_outside, kernels::sdf::box(l, lo, hi));
      worst_wall = std::min(worst_wall, solid_phi(sim.model(), sim.state(), x));
    }
  }
  EXPECT_LT(worst_outside, 0.1 * h);
  EXPECT_GT(worst_wall, -0.1 * h);
}

// An open cup (inner radius 6 cm, height 10 cm, walls 2 voxels) half full, tilted to 120
// degrees over 1.2 s: it empties through its opening (more than 80% of the liquid is out
// after 2 s) and never through its walls: a particle that leaves the cavity does so above
// the rim minus one voxel (in the cup's frame), and none is ever inside the wall by more
// than 0.1 voxel. FLIP 0.95 without viscosity (the engine's least damped setting): the
// pour stays bounded, every particle slower than 5 m/s (free fall from the cup to the
// floor gives 3.1 m/s; measured 3.13 after the fix; before boundary faces carried the
// solid's velocity a drop on the lip reached 5000 m/s by step 145, so this test ran at PIC:
// tests/engine/flip_stability_test.cpp).
TEST(SceneMovingSolids, OpenCupTiltedEmptiesThroughItsOpening) {
  const double h = 0.01, r = 0.06, ht = 0.10, t = 2 * h;
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = h;
  model->domain = Eigen::AlignedBox3d(Eigen::Vector3d(-0.6, -0.6, 0), Eigen::Vector3d(0.6, 0.6, 1.0));  // a floor
  model->flip_ratio = 0.95;
  model->viscosity = 0.0;
  SolidModel cup;
  cup.name = "cup";
  cup.level_set = kernels::LevelSet::from_function(
      [&](const Eigen::Vector3d& x) { return kernels::sdf::cup(x, r, ht, t); }, Eigen::Vector3d(-r - t, -r - t, -t),
      Eigen::Vector3d(r + t, r + t, ht + t), h / 2);
  const Eigen::Vector3d base(0.0, 0.0, 0.5);
  cup.poses.clear();
  for (int i = 0; i <= 200; ++i) {
    const double a = (2 * M_PI / 3) * std::min(1.0, i / 120.0);
    cup.poses.push_back(pose(a, Eigen::Vector3d::UnitX(), base));
  }
  model->solids.push_back(cup);
  auto p = kernels::seed_particles(
      [&](const Eigen::Vector3d& x) { return kernels::sdf::cup_cavity(x - base, r, 0.05); },
      Eigen::AlignedBox3d(base + Eigen::Vector3d(-r, -r, 0), base + Eigen::Vector3d(r, r, 0.05)), h);
  const std::size_t n = p.size();
  Simulator sim(model, make_state(*model, std::move(p)));
  auto in_cavity = [&](const Eigen::Vector3d& l) { return std::hypot(l.x(), l.y()) < r && l.z() > 0 && l.z() < ht; };
  std::vector<char> inside(n, 1);
  double worst_wall = 1, lowest_exit = 1, worst_speed = 0;
  for (int i = 0; i < 200; ++i) {
    sim.step();
    for (const Vec3f& v : sim.state().velocity) worst_speed = std::max(worst_speed, static_cast<double>(kernels::norm(v)));
    const kernels::Pose& ps = sim.state().solid_pose[0];
    for (std::size_t j = 0; j < n; ++j) {
      const Vec3f& x = sim.state().position[j];
      const Eigen::Vector3d l = ps.to_local(Eigen::Vector3d(x.x, x.y, x.z));
      const bool now = in_cavity(l);
      if (inside[j] && !now) lowest_exit = std::min(lowest_exit, l.z());
      inside[j] = now ? 1 : 0;
      worst_wall = std::min(worst_wall, solid_phi(sim.model(), sim.state(), x));
    }
  }
  std::size_t out = 0;
  for (char c : inside) out += c ? 0 : 1;
  EXPECT_GT(static_cast<double>(out), 0.8 * static_cast<double>(n));
  EXPECT_GT(lowest_exit, ht - h);
  EXPECT_GT(worst_wall, -0.1 * h);
  EXPECT_LT(worst_speed, 5.0);
}

// Conservation over 5 s of sloshing in a box moved back and forth (amplitude 2 cm,
// period 2 s: below the first sloshing mode, 1.2 Hz, so that no wave breaks; breaking
// waves make droplets, and droplets legitimately add level-set volume): no particle is lost (all finite, inside the container), none inside a
// solid after any step (solid distance >= -0.1 voxel), and the liquid volume from the
// particle level set drifts less than 3%.
TEST(SceneConservation, SloshingInAMovingBoxForFiveSeconds) {
  const double h = 0.02;
  const Eigen::Vector3d lo(-0.2, -0.1, 0), hi(0.2, 0.1, 0.3);
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = h;
  SolidModel box;
  box.level_set = kernels::LevelSet::from_function(
      [&](const Eigen::Vector3d& x) { return kernels::sdf::hollow_box(x, lo, hi, 2 * h); }, lo, hi, h / 2);
  box.poses.clear();
  for (int i = 0; i <= 500; ++i)
    box.poses.push_back(pose(0, Eigen::Vector3d::UnitZ(), Eigen::Vector3d(0.02 * std::sin(M_PI * i * 0.01), 0, 0.1)));
  model->solids.push_back(box);
  const Eigen::Vector3d off(0, 0, 0.1);
  auto p = kernels::seed_particles(
      [&](const Eigen::Vector3d& x) { return kernels::sdf::box(x - off, lo, Eigen::Vector3d(hi.x(), hi.y(), 0.12)); },
      Eigen::AlignedBox3d(off + lo, off + hi), h);
  const std::size_t n = p.size();
  Simulator sim(model, make_state(*model, std::move(p)));
  sim.step();
  const double v0 = liquid_volume(sim.model(), sim.state());
  double worst_wall = 1, worst_drift = 0;
  for (int i = 1; i < 500; ++i) {
    sim.step();
    ASSERT_EQ(sim.state().num_particles(), n);
    for (const Vec3f& x : sim.state().position) worst_wall = std::min(worst_wall, solid_phi(sim.model(), sim.state(), x));
    worst_drift = std::max(worst_drift, std::abs(liquid_volume(sim.model(), sim.state()) - v0) / v0);
  }
  EXPECT_GT(worst_wall, -0.1 * h);
  EXPECT_LT(worst_drift, 0.03);
}
