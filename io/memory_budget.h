// @file memory_budget.h
// @brief Refuse a run up front when its liquid would not fit in memory (issue 10), instead of
// being killed by the kernel's OOM killer minutes into the pass.
//
// The estimate is made from the resolved scene alone, before anything is seeded or simulated:
//   particles   fill volume / spacing³ (seeding puts one particle per sub-cell of side
//               spacing = h/2, kernels/seed.h), the volume's length scale grown by one spacing
//               on every side (the sub-cells the surface cuts), or the count the scene gives;
//   engine      300 B per particle: 237 B/particle peak RSS measured on the 843,697-particle
//               dam break (README, "Liquid engine": particles, sparse grids, pressure
//               workspace, multigrid), +25% for the grids of a liquid that spreads;
//   analysis    (`decant plan` only) the streamline analyser's ring of 4K positions, its
//               sums and best segment: 1.6 kB/particle measured at K = 21
//               (bench/streamline_bench.cpp, bytes_per_particle), + 48 B per extra step of K;
//   frames      the particle copies in flight to the frame sinks (max_frame_lag + 1 frames of
//               position, velocity, id: 28 B each) and six filmstrip snapshots (16 B each);
//   solids      narrow-band level sets of the obstacle boxes and meshes at the liquid's voxel
//               (6 voxels thick over their surface, 16 B per voxel with OpenVDB's overhead).
// Every figure rounds up; the estimate is an upper bound for the scenes in bench/ and tests/.
#pragma once

#include <Eigen/Geometry>

#include <cstddef>
#include <string>

#include "io/scene.h"

namespace decant::io {

struct MemoryEstimate {
  double particles = 0;       // estimated particle count
  std::string driver;         // the JSON pointer that sets the count, e.g. "/liquid/particle_spacing"
  double engine_bytes = 0;
  double analysis_bytes = 0;  // 0 unless with_analysis
  double frame_bytes = 0;
  double solid_bytes = 0;
  double total_bytes() const { return engine_bytes + analysis_bytes + frame_bytes + solid_bytes; }
  std::string describe() const;  // "~1.2e6 particles: engine 360 MB + analysis 1.9 GB + …"
};

// `with_analysis`: the planning loop's streamline analysis runs beside the simulation.
MemoryEstimate estimate_memory(const Scene& scene, bool with_analysis);

// A block of liquid seeded 8 particles per voxel (kernels/seed.h: spacing h/2), e.g. the C
// API's decant_simulator_create_box: (⌈size/spacing⌉ + 1) particles along each axis, the
// engine's 300 B each, the frames in flight. `driver` names the parameter that sets it.
MemoryEstimate estimate_block_memory(const Eigen::AlignedBox3d& liquid, double voxel_size, const std::string& driver);

// Physical memory (sysconf), or the cgroup's memory.max when that is lower.
double available_memory_bytes();

// The default budget: half of available_memory_bytes() (the rest for the OS, the page
// cache and the other processes on a shared machine).
double default_memory_budget_bytes();

// Parses a budget: "8G", "500M", "1.5GiB", "123456789" (bytes) or "40%" (of
// available_memory_bytes()). Throws decant::Error naming `what` and the expected form.
double parse_memory_budget(const std::string& text, const std::string& what);

// Throws decant::Error "FILE: DRIVER: the run needs ~X (estimate); expected at most the
// memory budget Y (…)" when estimate.total_bytes() > budget_bytes.
void check_memory_budget(const Scene& scene, const MemoryEstimate& estimate, double budget_bytes,
                         const std::string& budget_source);

// The same for a run that is not a scene file: "WHAT: the run would need ~X (estimate);
// expected at most the memory budget Y (SOURCE): HINT".
void check_memory_budget(const std::string& what, const MemoryEstimate& estimate, double budget_bytes,
                         const std::string& budget_source, const std::string& hint);

// Bytes as "1.5 GB" (powers of 1000, three digits).
std::string format_bytes(double bytes);

}  // namespace decant::io
