// @file det_sum.h
// @brief det_sum(n, threaded, f): the sum of f(i) over [0, n) in double, the same for any
//        thread count: fixed chunks of 4096 terms, each summed in index order, then the
//        chunk sums in chunk order. The dot products of the pressure and viscosity CG.
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

#include "kernels/parallel_range.h"

namespace decant::kernels {

inline constexpr std::size_t kDetSumChunk = 4096;

template <class F>
double det_sum(std::size_t n, bool threaded, F&& f) {
  const std::size_t nchunks = (n + kDetSumChunk - 1) / kDetSumChunk;
  std::vector<double> part(nchunks, 0.0);
  for_range(nchunks, 1, threaded, [&](std::size_t c0, std::size_t c1) {
    for (std::size_t c = c0; c < c1; ++c) {
      double s = 0;
      const std::size_t e = std::min(n, (c + 1) * kDetSumChunk);
      for (std::size_t i = c * kDetSumChunk; i < e; ++i) s += f(i);
      part[c] = s;
    }
  });
  double s = 0;
  for (double p : part) s += p;
  return s;
}

}  // namespace decant::kernels
