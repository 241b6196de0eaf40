// FLIP stability next to solids (issue 3): at FLIP 0.95 a splash that lands in or on a
// container stays bounded. The failure this guards against: extrapolation filled the
// closed (solid) faces with the liquid's velocity, so the grid carried a drop on a wall
// into the wall every substep, push-out put it back where it was, and G2P's FLIP delta
// (extrapolated minus transferred velocity at the closed faces) plus gravity accumulated
// in its velocity while it did not move: 3 -> 5000 m/s in 17 steps on the cup's lip in
// the tilted-cup pour (SceneMovingSolids.OpenCupTiltedEmptiesThroughItsOpening, which
// had to run at PIC). Now the solid's boundary faces carry its velocity
// (kernels::set_solid_faces) and the normal component of a particle touching them takes
// PIC (kernels::grid_to_particles with the boundary flags).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "engine/simulator.h"
#include "kernels/level_set.h"
#include "kernels/seed.h"

using namespace decant;
using namespace decant::engine;
using kernels::Vec3f;

namespace {

struct Energy {
  double kinetic = 0, mechanical = 0, max_speed = 0;  // per particle: J/kg, J/kg, m/s
};

Energy energy(const FluidState& s, double g) {
  Energy e;
  for (std::size_t j = 0; j < s.num_particles(); ++j) {
    const double v2 = kernels::dot(s.velocity[j], s.velocity[j]);
    e.kinetic += 0.5 * v2;
    e.mechanical += 0.5 * v2 + g * s.position[j].z;
    e.max_speed = std::max(e.max_speed, std::sqrt(v2));
  }
  const double n = static_cast<double>(s.num_particles());
  e.kinetic /= n;
  e.mechanical /= n;
  return e;
}

}  // namespace

// A column of water (6 x 6 x 15 cm, 4320 particles) falls 25 cm into an open cup (inner
// radius 6 cm, height 10 cm, walls 2 voxels) standing on the floor, at FLIP 0.95 and
// mu = 0 (no viscous damping: the worst case), for 1.5 s. It splashes against the bottom,
// the walls and the rim. Bounds, with what was measured after the fix:
//  - max particle speed < 4 m/s: free fall from the column's top to the cup's bottom
//    gives sqrt(2 g 0.45) = 3.0 m/s, and a splash does not exceed its source by more
//    than ~30%;
//  - the mechanical energy per particle (1/2 v^2 + g z) never exceeds its start by more
//    than 2% of the start (the flow only dissipates; the projection and the transfers add
//    nothing beyond rounding and the seeding jitter);
//  - at the end the kinetic energy is below 10% of the potential energy released
//    (the splash settles instead of being pumped).
TEST(SceneFlipStability, ColumnLandingInACupStaysBounded) {
  const double h = 0.01, r = 0.06, ht = 0.10, t = 2 * h, g = 9.81;
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = h;
  model->flip_ratio = 0.95;
  model->viscosity = 0.0;
  model->domain = Eigen::AlignedBox3d(Eigen::Vector3d(-0.3, -0.3, 0), Eigen::Vector3d(0.3, 0.3, 0.8));
  SolidModel cup;
  cup.name = "cup";
  cup.level_set = kernels::LevelSet::from_function(
      [&](const Eigen::Vector3d& x) { return kernels::sdf::cup(x, r, ht, t); }, Eigen::Vector3d(-r - t, -r - t, -t),
      Eigen::Vector3d(r + t, r + t, ht + t), h / 2);
  cup.poses.front().translation = Eigen::Vector3d(0, 0, t);  // its bottom on the floor
  model->solids.push_back(cup);
  const Eigen::Vector3d lo(-0.03, -0.03, 0.30), hi(0.03, 0.03, 0.45);
  auto p = kernels::seed_particles([&](const Eigen::Vector3d& x) { return kernels::sdf::box(x, lo, hi); },
                                   Eigen::AlignedBox3d(lo, hi), h);
  Simulator sim(model, make_state(*model, std::move(p)));
  const Energy e0 = energy(sim.state(), g);
  double worst_speed = 0, worst_gain = -1e30;
  int worst_step = -1;
  for (int i = 0; i < 150; ++i) {
    sim.step();
    const Energy e = energy(sim.state(), g);
    if (e.max_speed > worst_speed) {
      worst_speed = e.max_speed;
      worst_step = i;
    }
    worst_gain = std::max(worst_gain, (e.mechanical - e0.mechanical) / e0.mechanical);
  }
  const Energy end = energy(sim.state(), g);
  const double released = e0.mechanical - (end.mechanical - end.kinetic);
  std::printf("max speed %.3f m/s (step %d), worst energy gain %.4f, end kinetic/released %.4f\n", worst_speed,
              worst_step, worst_gain, end.kinetic / released);
  EXPECT_LT(worst_speed, 4.0) << "at step " << worst_step;
  EXPECT_LT(worst_gain, 0.02);
  EXPECT_LT(end.kinetic, 0.1 * released);
}
