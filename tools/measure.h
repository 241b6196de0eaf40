// @file measure.h
// @brief The small measurements the benchmark commands (bench, bench paper, scale) report:
// medians, the load average, CPU time and peak RSS of this process or its children
// (the last two from kernels/process_time.h).
#pragma once

#include <algorithm>
#include <cmath>
#include <fstream>
#include <vector>

#include "kernels/process_time.h"

namespace decant::cli {

// Median of the values; NaN when there are none.
inline double median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// The 1-minute load average (/proc/loadavg); NaN when unreadable.
inline double load_average() {
  std::ifstream f("/proc/loadavg");
  double l = std::nan("");
  f >> l;
  return l;
}

// CPU time and peak RSS: kernels/process_time.h (the planner layer uses them too).
using kernels::children_cpu_seconds;
using kernels::cpu_seconds;
using kernels::peak_rss_bytes;
using kernels::process_cpu_seconds;

}  // namespace decant::cli
