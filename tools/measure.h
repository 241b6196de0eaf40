// @file measure.h
// @brief The small measurements the benchmark commands (bench, bench paper, scale) report:
// medians, the load average, CPU time and peak RSS of this process or its children.
#pragma once

#include <sys/resource.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <vector>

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

// CPU seconds (user + system) used so far: by this process, or by its waited-for children.
inline double cpu_seconds(int who) {
  rusage ru{};
  getrusage(who, &ru);
  return static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}
inline double process_cpu_seconds() { return cpu_seconds(RUSAGE_SELF); }
inline double children_cpu_seconds() { return cpu_seconds(RUSAGE_CHILDREN); }

// Peak resident set of this process, bytes.
inline long peak_rss_bytes() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss * 1024L;  // Linux reports KiB
}

}  // namespace decant::cli
