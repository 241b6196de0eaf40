// @file seed.h
// @brief Seeding liquid particles in a region: 8 per voxel (2 x 2 x 2, each jittered
// inside its sub-cell by a counter-based hash of a fixed seed), up to a height or a count.
#pragma once

#include <Eigen/Geometry>

#include <cstdint>
#include <functional>
#include <limits>
#include <vector>

#include "kernels/vec3.h"

namespace decant::kernels {

struct SeedOptions {
  double max_height = std::numeric_limits<double>::infinity();  // keep z < max_height (world)
  std::size_t max_count = 0;   // 0: all; else the max_count lowest particles (by z, then order)
  double jitter = 0.5;         // fraction of the sub-cell half-width (h/4) jittered, in [0, 1]
  uint64_t seed = 20160101;
};

// Particles at the voxel sub-cell centres ((i + 1/4 or 3/4) h, ...) of the voxels that
// overlap `bounds`, jittered, kept where region(x) < 0 (world frame, metres). The order is
// voxel x-major, then y, then z, then the sub-cell: deterministic.
std::vector<Vec3f> seed_particles(const std::function<double(const Eigen::Vector3d&)>& region,
                                  const Eigen::AlignedBox3d& bounds, double h,
                                  const SeedOptions& options = {});

}  // namespace decant::kernels
