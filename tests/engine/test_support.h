// Set-ups the engine tests share: a box of seeded particles, and the solids (walls and
// containers) at a state's current poses, for "no particle inside a solid" checks.
#pragma once

#include <Eigen/Geometry>
#include <vector>

#include "engine/simulator.h"
#include "kernels/level_set.h"
#include "kernels/seed.h"
#include "kernels/solids.h"

namespace decant::engine::test_support {

// Particles seeded in the box [lo, hi] at voxel h (8 per voxel, kernels/seed.h).
inline std::vector<kernels::Vec3f> seed_box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, double h) {
  const Eigen::AlignedBox3d b(lo, hi);
  return kernels::seed_particles([&](const Eigen::Vector3d& x) { return kernels::sdf::box(x, lo, hi); }, b, h);
}

// The model's walls and solids, each held at the state's current pose.
inline kernels::SolidSet solids_at(const FluidModel& m, const FluidState& s) {
  kernels::SolidSet set;
  set.walls.enabled = m.domain.has_value();
  if (m.domain) {
    set.walls.lo = m.domain->min();
    set.walls.hi = m.domain->max();
  }
  for (std::size_t k = 0; k < m.solids.size(); ++k) {
    kernels::RigidMotion rm;
    rm.begin = rm.end = s.solid_pose[k];
    set.solids.push_back(kernels::SolidInstance::make(*m.solids[k].level_set, rm, 1.0));
  }
  return set;
}

// Signed distance of x to the nearest solid (negative inside one).
inline double solid_phi(const kernels::SolidSet& set, const kernels::Vec3f& x) {
  return kernels::sample_solids(set, Eigen::Vector3d(x.x, x.y, x.z), false).phi;
}

}  // namespace decant::engine::test_support
