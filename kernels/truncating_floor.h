// @file truncating_floor.h
// @brief truncating_floor(g): floor(g) by truncation, for |g| < 2^31 (grid cells).
//
// The same double as std::floor(g) for every g whose floor fits an int, except that -0.0
// gives +0.0; cast to int outside the range, both give INT_MIN (x86's conversion). Why not
// std::floor: without SSE4.1 (the x86-64 baseline this builds for) it is a 10-instruction
// sequence, this a truncation, a conversion back and a compare. The perf samples of G2P and
// P2G's scatter showed about a fifth on the floors (dam break, 105k particles, 1 thread);
// the level set's sampler floors every sample's cell (kernels/level_set.cpp).
#pragma once

namespace decant::kernels {

inline double truncating_floor(double g) {
  const double t = static_cast<double>(static_cast<int>(g));
  return t > g ? t - 1.0 : t;
}

}  // namespace decant::kernels
