// tools/surface_distance.h against spheres, whose distances are known: particles on a
// lattice filling a ball of radius R give the surface of the union of their spheres of
// radius r, a sphere of radius ≈ R + r up to the lattice's roughness (≤ the spacing s).
#include "tools/surface_distance.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "kernels/error.h"

namespace {

using decant::kernels::Vec3f;

// A cubic lattice of spacing s filling the ball of radius R around c.
std::vector<Vec3f> ball(double R, double s, double cx = 0) {
  std::vector<Vec3f> p;
  const int n = static_cast<int>(std::ceil(R / s));
  for (int i = -n; i <= n; ++i)
    for (int j = -n; j <= n; ++j)
      for (int k = -n; k <= n; ++k) {
        const double x = (i + 0.5) * s, y = (j + 0.5) * s, z = (k + 0.5) * s;
        if (x * x + y * y + z * z <= R * R)
          p.push_back({static_cast<float>(x + cx), static_cast<float>(y), static_cast<float>(z)});
      }
  return p;
}

constexpr double kSpacing = 0.003, kVoxel = 0.0015, kRadius = 0.003;

TEST(SurfaceDistance, SurfaceOfABallIsASphereOfRadiusRPlusR) {
  const auto s = decant::cli::liquid_surface(ball(0.045, kSpacing), kRadius, kVoxel);
  ASSERT_GT(s.vertices.size(), 1000u);
  double mean = 0;
  for (const auto& v : s.vertices) mean += v.length();
  mean /= static_cast<double>(s.vertices.size());
  // The outermost lattice points sit between R − s and R from the centre: the union's
  // surface lies within [R − s + r, R + r]; its mean within that band.
  EXPECT_GT(mean, 0.045 - kSpacing + kRadius);
  EXPECT_LT(mean, 0.045 + kRadius + 0.5 * kVoxel);
}

TEST(SurfaceDistance, ASurfaceIsWithinHalfAVoxelOfItself) {
  const auto s = decant::cli::liquid_surface(ball(0.045, kSpacing), kRadius, kVoxel);
  // Every vertex is on the surface; its closest surface sample is within about half a
  // voxel (ClosestSurfacePoint samples one point per surface voxel).
  EXPECT_LT(decant::cli::symmetric_mean_distance(s, s), 0.5 * kVoxel);
}

TEST(SurfaceDistance, ConcentricSpheresAreTheirRadiiApart) {
  const auto a = decant::cli::liquid_surface(ball(0.045, kSpacing), kRadius, kVoxel);
  const auto b = decant::cli::liquid_surface(ball(0.060, kSpacing), kRadius, kVoxel);
  // 15 mm apart; each surface is off its sphere by less than the spacing (lattice), the
  // means by much less; plus the half-voxel sample floor.
  EXPECT_NEAR(decant::cli::symmetric_mean_distance(a, b), 0.015, 0.5 * kSpacing);
}

TEST(SurfaceDistance, ShiftedSphereIsHalfTheShiftAwayOnAverage) {
  // Sphere B = sphere A moved by d ≪ R: a point of A at angle θ to the shift is d |cos θ|
  // from B; the mean of |cos θ| over a sphere is 1/2.
  const double d = 0.006;
  const auto a = decant::cli::liquid_surface(ball(0.045, kSpacing), kRadius, kVoxel);
  const auto b = decant::cli::liquid_surface(ball(0.045, kSpacing, d), kRadius, kVoxel);
  EXPECT_NEAR(decant::cli::symmetric_mean_distance(a, b), 0.5 * d, 0.5 * kVoxel);
}

TEST(SurfaceDistance, EmptyIsNaNAndTooSmallARadiusThrows) {
  const auto a = decant::cli::liquid_surface({}, kRadius, kVoxel);
  const auto b = decant::cli::liquid_surface(ball(0.02, kSpacing), kRadius, kVoxel);
  EXPECT_TRUE(std::isnan(decant::cli::symmetric_mean_distance(a, b)));
  EXPECT_THROW(decant::cli::liquid_surface(ball(0.02, kSpacing), kVoxel, kVoxel), decant::Error);
}

}  // namespace
