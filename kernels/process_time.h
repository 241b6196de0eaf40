// @file process_time.h
// @brief CPU time and peak memory of this process (getrusage): what the planning loop
//        reports per pass (busy cores = CPU / wall) and what the benchmark commands
//        (tools/measure.h) print. Here, not in tools/, because the planner layer uses it
//        and layers point down only.
#pragma once

#include <sys/resource.h>

namespace decant::kernels {

// CPU seconds (user + system) used so far: by this process (RUSAGE_SELF), or by its
// waited-for children (RUSAGE_CHILDREN).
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

}  // namespace decant::kernels
