#include "kernels/finite.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>
#include <limits>
#include <vector>

using decant::kernels::count_non_finite;

TEST(Finite, CountsNanAndInfExactly) {
  std::vector<float> v(100000, 1.0f);
  v[0] = std::numeric_limits<float>::quiet_NaN();
  v[77777] = std::numeric_limits<float>::infinity();
  v[99999] = -std::numeric_limits<float>::infinity();
  EXPECT_EQ(count_non_finite(std::span<const float>(v)), 3u);
  EXPECT_EQ(count_non_finite(std::span<const float>(v), /*threaded=*/false), 3u);
  // Small grain forces many blocks; the integer count is exact whatever the split.
  EXPECT_EQ(count_non_finite(std::span<const float>(v), true, 7), 3u);
}

TEST(Finite, EmptyAndCleanArraysHaveNone) {
  std::vector<double> empty, clean(1000, -2.5);
  EXPECT_EQ(count_non_finite(std::span<const double>(empty)), 0u);
  EXPECT_EQ(count_non_finite(std::span<const double>(clean)), 0u);
}

TEST(Finite, SameCountOnOneThread) {
  tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
  std::vector<double> v(50000, 0.0);
  for (std::size_t i = 0; i < v.size(); i += 1000) v[i] = std::nan("");
  EXPECT_EQ(count_non_finite(std::span<const double>(v), true, 64), 50u);
}
