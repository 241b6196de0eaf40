// LevelSet::Sampler against OpenVDB's BoxSampler, which it replaces with a leaf-cached read
// of the same eight corners: the values must be bitwise equal everywhere (inside the
// narrow band, across leaf boundaries, in the inside and outside tiles, far away).
#include "kernels/level_set.h"

#include <gtest/gtest.h>
#include <openvdb/tools/Interpolation.h>

#include <cmath>
#include <memory>
#include <random>

#include "kernels/level_set_vdb.h"

using namespace decant;

// A hollow box between lo and hi (walls 6 mm) at voxel 5 mm, its band 2 cm beyond: leaves,
// inside tiles and outside background for the sampler tests.
static std::shared_ptr<const kernels::LevelSet> hollow_box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  return kernels::LevelSet::from_function(
      [&](const Eigen::Vector3d& x) { return kernels::sdf::hollow_box(x, lo, hi, 0.006); }, lo - Eigen::Vector3d::Constant(0.02),
      hi + Eigen::Vector3d::Constant(0.02), 0.005);
}

TEST(LevelSetSampler, BitwiseEqualToBoxSampler) {
  // A hollow box (walls 6 mm) at voxel 5 mm: leaves, inside tiles and outside background.
  const Eigen::Vector3d lo(-0.1, -0.07, 0.0), hi(0.12, 0.08, 0.2);
  auto ls = hollow_box(lo, hi);
  const openvdb::FloatGrid& grid = *ls->impl().grid;
  auto acc = grid.getConstAccessor();
  kernels::LevelSet::Sampler s(*ls);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-0.2, 0.3);
  int in_band = 0, on_leaf_edge = 0;
  for (int i = 0; i < 200000; ++i) {
    Eigen::Vector3d x(u(rng), u(rng), u(rng));
    if (i % 4 == 0) x = x.array().round() * 0.04;  // exactly on voxel and leaf boundaries
    if (i % 4 == 1) x *= 0.5;                       // denser near the walls
    const openvdb::Vec3d idx = grid.worldToIndex(openvdb::Vec3d(x.x(), x.y(), x.z()));
    const double expected = openvdb::tools::BoxSampler::sample(acc, idx);
    const double got = s.value(x);
    ASSERT_EQ(got, expected) << "at (" << x.transpose() << ")";  // bitwise: the same operations
    in_band += std::abs(expected) < 0.999 * ls->background() ? 1 : 0;
    on_leaf_edge += (static_cast<int>(std::floor(idx[0])) & 7) == 7 ? 1 : 0;
  }
  // The points did cover the band and the leaf-edge fallback.
  EXPECT_GT(in_band, 10000);
  EXPECT_GT(on_leaf_edge, 10000);
  // The gradient is built on value(): below the floor (outer face z = -6 mm) it is -z exactly.
  const Eigen::Vector3d g = s.gradient(Eigen::Vector3d(0.0, 0.0, -0.012));
  EXPECT_NEAR(g.z(), -1.0, 1e-6);
}

// The same with a translated map (ScaleTranslateMap: the sampler's own to_index repeats
// its (x - t) * inv), and the slope bound (LevelSet::slope) holds: for random point pairs
// whose cells lie in the slot table's region, |value(p) - value(q)| <= sum_a slope_a
// |p_a - q_a| in index units (exact arithmetic; 1e-12 m for the rounding of two samples).
// For this signed distance sampled at voxel centres neighbours differ by at most a voxel
// (1-Lipschitz), so the bound is at most the voxel (plus float rounding, 1e-6).
TEST(LevelSetSampler, TranslatedMapAndSlopeBound) {
  const Eigen::Vector3d lo(-0.05, -0.04, 0.0), hi(0.06, 0.05, 0.1);
  const double voxel = 0.004;
  auto f = [&](const Eigen::Vector3d& x) { return kernels::sdf::hollow_box(x, lo, hi, 0.005); };
  auto plain = kernels::LevelSet::from_function(f, lo - Eigen::Vector3d::Constant(0.02), hi + Eigen::Vector3d::Constant(0.02), voxel);
  openvdb::FloatGrid::Ptr moved = plain->impl().grid->deepCopy();
  openvdb::math::Transform::Ptr tr = openvdb::math::Transform::createLinearTransform(voxel);
  tr->postTranslate(openvdb::Vec3d(0.0013, -0.0021, 0.0007));
  moved->setTransform(tr);
  auto ls = kernels::level_set_from_grid(moved);
  EXPECT_LE(plain->slope().maxCoeff(), voxel * (1 + 1e-6));
  EXPECT_GT(plain->slope().minCoeff(), 0.5 * voxel);
  EXPECT_EQ(ls->slope(), plain->slope());
  auto acc = moved->getConstAccessor();
  kernels::LevelSet::Sampler s(*ls);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-0.12, 0.18), d(-0.02, 0.02);
  int bounded = 0;
  for (int i = 0; i < 100000; ++i) {
    const Eigen::Vector3d x(u(rng), u(rng), u(rng));
    const openvdb::Vec3d idx = moved->worldToIndex(openvdb::Vec3d(x.x(), x.y(), x.z()));
    ASSERT_EQ(s.value(x), openvdb::tools::BoxSampler::sample(acc, idx)) << "at (" << x.transpose() << ")";
    const Eigen::Vector3d i0 = ls->to_index(x);
    ASSERT_EQ(i0, Eigen::Vector3d(idx[0], idx[1], idx[2]));
    const Eigen::Vector3d y = x + Eigen::Vector3d(d(rng), d(rng), d(rng));
    const Eigen::Vector3d i1 = ls->to_index(y);
    if (!ls->covers(i0.cwiseMin(i1), i0.cwiseMax(i1))) continue;
    ++bounded;
    ASSERT_LE(std::abs(s.value(x) - s.value(y)), ls->slope().dot((i1 - i0).cwiseAbs()) + 1e-12)
        << "from (" << x.transpose() << ") to (" << y.transpose() << ")";
  }
  EXPECT_GT(bounded, 20000);
}

// The sampler's cell floor (an exact truncation-based floor, not std::floor) at the points
// where a floor can go wrong: index coordinates on the lattice, one ulp either side of it,
// negative ones and -0.0; bitwise BoxSampler (which floors with std::floor) at each.
TEST(LevelSetSampler, CellFloorOnTheLatticeIsBoxSamplers) {
  const Eigen::Vector3d lo(-0.1, -0.07, -0.05), hi(0.12, 0.08, 0.2);
  auto ls = hollow_box(lo, hi);
  const openvdb::FloatGrid& grid = *ls->impl().grid;
  auto acc = grid.getConstAccessor();
  kernels::LevelSet::Sampler s(*ls);
  int checked = 0;
  for (int i = -30; i <= 30; i += 3)
    for (int j = -20; j <= 20; j += 4)
      for (int k = -16; k <= 44; k += 5)
        for (int nudge = -1; nudge <= 1; ++nudge) {
          Eigen::Vector3d x(i * 0.005, j * 0.005, k * 0.005);
          if (nudge != 0)
            for (int a = 0; a < 3; ++a) x[a] = std::nextafter(x[a], nudge * 1.0);
          if (i == 0 && nudge == 0) x.x() = -0.0;
          const openvdb::Vec3d idx = grid.worldToIndex(openvdb::Vec3d(x.x(), x.y(), x.z()));
          ASSERT_EQ(s.value(x), openvdb::tools::BoxSampler::sample(acc, idx)) << "at (" << x.transpose() << ")";
          ++checked;
        }
  EXPECT_GT(checked, 9000);
}
