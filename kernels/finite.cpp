#include "kernels/finite.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <cmath>
#include <functional>

namespace decant::kernels {
namespace {

template <class T>
std::size_t count_serial(const T* data, std::size_t begin, std::size_t end) {
  std::size_t n = 0;
  for (std::size_t i = begin; i < end; ++i) n += std::isfinite(data[i]) ? 0 : 1;
  return n;
}

template <class T>
std::size_t count_impl(std::span<const T> values, bool threaded, std::size_t grain) {
  if (!threaded || values.size() <= grain) return count_serial(values.data(), 0, values.size());
  // Integer sums are associative: the result is exact whatever the split.
  return tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, values.size(), grain), std::size_t{0},
      [&](const tbb::blocked_range<std::size_t>& r, std::size_t acc) {
        return acc + count_serial(values.data(), r.begin(), r.end());
      },
      std::plus<>());
}

}  // namespace

std::size_t count_non_finite(std::span<const float> values, bool threaded, std::size_t grain) {
  return count_impl(values, threaded, grain);
}
std::size_t count_non_finite(std::span<const double> values, bool threaded, std::size_t grain) {
  return count_impl(values, threaded, grain);
}

}  // namespace decant::kernels
