// @file measure.h
// @brief The small measurements the benchmark commands (bench, bench paper, scale) report:
// medians, the load average, CPU time and peak RSS of this process or its children
// (the last two from kernels/process_time.h).
#pragma once

#include <sched.h>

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

// The logical CPUs this process may run on (its affinity mask), in increasing order; empty
// when the mask cannot be read. `decant --cpus` checks against it, `scale --per-core` pins
// one run to each.
inline std::vector<int> allowed_cpus() {
  std::vector<int> cpus;
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  if (sched_getaffinity(0, sizeof(allowed), &allowed) != 0) return cpus;
  for (int c = 0; c < CPU_SETSIZE; ++c)
    if (CPU_ISSET(c, &allowed)) cpus.push_back(c);
  return cpus;
}

// CPU time and peak RSS: kernels/process_time.h (the planner layer uses them too).
using kernels::children_cpu_seconds;
using kernels::cpu_seconds;
using kernels::peak_rss_bytes;
using kernels::process_cpu_seconds;

}  // namespace decant::cli
