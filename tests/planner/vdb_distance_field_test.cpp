// The OpenVDB distance field against the analytic distance to a box (a table top).
#include "planner/vdb_distance_field.h"

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <random>

using namespace decant;

namespace {
double box_distance(const Eigen::Vector3d& p, const Eigen::Vector3d& half) {
  const Eigen::Vector3d q = p.cwiseAbs() - half;
  return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
}
}  // namespace

// Off the faces the distance is linear, which trilinear interpolation reproduces to float
// precision (1e-5 m). Near the edges of the 5-voxel-thick slab it is curved, and a stencil
// 2 voxels off the surface can straddle the edge: measured up to 0.21 voxel there, so the
// tolerance is 0.25 voxel (2.5 mm at 1 cm voxels; c_obs margins are 1 cm). Gradients: along the true gradient within 0.2 (measured 0.12 at worst,
// next to the edges; central differences of the interpolant over one voxel).
TEST(VdbDistanceField, MatchesTheBoxDistance) {
  const Eigen::Vector3d size(0.8, 1.2, 0.05), half = 0.5 * size;
  planner::VdbDistanceField::Options o;
  o.voxel_size = 0.01;
  o.max_distance = 0.2;
  planner::VdbDistanceField f(kernels::box_mesh(size), o);
  std::cout << "distance field of a 0.8 x 1.2 x 0.05 m box: " << f.active_voxels() << " voxels, built in "
            << f.build_seconds() << " s\n";
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> U(-1, 1);
  int checked = 0;
  for (int i = 0; i < 20000; ++i) {
    const Eigen::Vector3d p(0.6 * U(rng), 0.8 * U(rng), 0.2 * U(rng));
    const double want = box_distance(p, half);
    if (want < 0.02 || want > 0.17) continue;  // 2 voxels off the surface, 3 short of the band
    Eigen::Vector3d g;
    const double d = f.distance(p, &g);
    EXPECT_NEAR(d, want, 0.25 * o.voxel_size) << p.transpose();
    Eigen::Vector3d gw;
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d a = p, b = p;
      a[k] += 1e-6;
      b[k] -= 1e-6;
      gw[k] = (box_distance(a, half) - box_distance(b, half)) / 2e-6;
    }
    EXPECT_LT((g - gw).norm(), 0.2) << p.transpose();
    ++checked;
  }
  EXPECT_GT(checked, 2000);
  // Beyond the band: at least max_distance, zero gradient.
  Eigen::Vector3d g;
  EXPECT_GE(f.distance(Eigen::Vector3d(0, 0, 1.0), &g), o.max_distance);
  EXPECT_EQ(g.norm(), 0.0);
  EXPECT_DOUBLE_EQ(f.max_distance(), 0.2);
}
