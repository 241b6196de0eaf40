// @file parallel_range.h
// @brief for_range(n, grain, threaded, f): f(begin, end) over [0, n), split by oneTBB in
//        chunks of at least `grain` when `threaded` (and n > grain), else one serial call.
//        The kernels' one loop shape; serial mode is what the determinism tests compare.
#pragma once

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cstddef>

namespace decant::kernels {

template <class F>
void for_range(std::size_t n, std::size_t grain, bool threaded, F&& f) {
  if (threaded && n > grain)
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, grain),
                      [&](const tbb::blocked_range<std::size_t>& r) { f(r.begin(), r.end()); });
  else
    f(std::size_t{0}, n);
}

}  // namespace decant::kernels
