// Memory estimate of a run and the budget check (see memory_budget.h for the figures).
#include "io/memory_budget.h"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "engine/fluid_model.h"
#include "kernels/error.h"

namespace decant::io {

namespace {

constexpr double kEngineBytesPerParticle = 300;     // 237 B measured, +25% (memory_budget.h)
constexpr double kAnalysisBytesAtK21 = 1600;        // bench/streamline_bench.cpp, K = 21
constexpr double kAnalysisBytesPerWindowStep = 48;  // 4 ring slots of a Vec3f per step of K
constexpr double kFrameBytesPerParticle = 28;       // position + velocity (Vec3f) + id (int64)
constexpr double kSnapshotBytesPerParticle = 16;    // filmstrip: position + speed
constexpr int kSnapshots = 6;
constexpr double kBandVoxels = 6;                   // narrow band: 3 voxels each side
constexpr double kBytesPerBandVoxel = 16;           // float + OpenVDB leaf/mask overhead

// Volume V grown by one spacing on every side, as if it were a cube: (V^⅓ + s)³.
double padded_count(double volume, double spacing) {
  const double side = std::cbrt(std::max(volume, 0.0)) + spacing;
  return side * side * side / (spacing * spacing * spacing);
}

double fill_volume(const ContainerSpec& c) {
  const FillSpec fill = c.fill.value_or(FillSpec{});
  if (c.geometry) {
    const planner::ContainerGeometry& g = *c.geometry;
    switch (fill.kind) {
      case FillSpec::Kind::Fraction: return planner::cavity_volume_below(g, planner::fill_height(g, fill.value));
      case FillSpec::Kind::Height: return planner::cavity_volume_below(g, std::min(fill.value, g.rim_height));
      case FillSpec::Kind::Particles: return g.cavity_volume;
    }
  }
  // Not analysed: the mesh's bounding box bounds the cavity.
  return c.surface.bounds().isEmpty() ? 0.0 : c.surface.bounds().volume();
}

double surface_area_of_box(const Eigen::Vector3d& e) {
  return 2 * (e.x() * e.y() + e.y() * e.z() + e.z() * e.x());
}

}  // namespace

MemoryEstimate estimate_memory(const Scene& scene, bool with_analysis) {
  MemoryEstimate m;
  double spacing = scene.liquid.particle_spacing > 0 ? scene.liquid.particle_spacing : 0.005;
  double volume = 0;
  if (scene.source) volume += fill_volume(*scene.source);
  for (const BoxSpec& b : scene.liquid.boxes) volume += b.size.prod();
  for (const ContainerSpec& c : scene.containers)
    if (c.fill) volume += fill_volume(c);
  m.driver = "/liquid/particle_spacing";
  m.particles = padded_count(volume, spacing);
  if (scene.liquid.particle_count > 0) {
    // The spacing follows from the count (io/scene_to_liquid.cpp): exactly that many.
    m.particles = static_cast<double>(scene.liquid.particle_count);
    m.driver = "/liquid/particle_count";
    spacing = std::cbrt(std::max(volume, 1e-12) / m.particles);
  } else if (scene.source && scene.source->fill && scene.source->fill->kind == FillSpec::Kind::Particles &&
             scene.source->fill->value < m.particles) {
    // The lowest n of the particles seeded in the whole cavity: at most n are kept.
    m.particles = scene.source->fill->value;
    m.driver = "/source/fill/particles";
  }
  const double h = 2 * spacing;  // the liquid's voxel (io/scene_to_liquid.h)

  m.engine_bytes = kEngineBytesPerParticle * m.particles;
  const engine::FluidModel defaults;
  m.frame_bytes = (kFrameBytesPerParticle * (defaults.max_frame_lag + 1) +
                   (with_analysis ? kSnapshotBytesPerParticle * kSnapshots : 0)) *
                  m.particles;
  if (with_analysis)
    m.analysis_bytes =
        (kAnalysisBytesAtK21 + kAnalysisBytesPerWindowStep * std::max(0, scene.planner.window - 21)) * m.particles;
  double area = 0;
  for (const BoxSpec& b : scene.boxes) area += surface_area_of_box(b.size + Eigen::Vector3d::Constant(6 * h));
  for (const MeshSpec& ms : scene.meshes)
    if (!ms.surface.bounds().isEmpty()) area += surface_area_of_box(ms.surface.bounds().sizes());
  m.solid_bytes = area / (h * h) * kBandVoxels * kBytesPerBandVoxel;
  return m;
}

MemoryEstimate estimate_block_memory(const Eigen::AlignedBox3d& liquid, double voxel_size, const std::string& driver) {
  MemoryEstimate m;
  m.driver = driver;
  if (liquid.isEmpty() || !(voxel_size > 0)) return m;
  const double spacing = 0.5 * voxel_size;  // 8 per voxel
  m.particles = 1;
  for (int a = 0; a < 3; ++a) m.particles *= std::ceil(liquid.sizes()[a] / spacing) + 1;
  m.engine_bytes = kEngineBytesPerParticle * m.particles;
  const engine::FluidModel defaults;
  m.frame_bytes = kFrameBytesPerParticle * (defaults.max_frame_lag + 1) * m.particles;
  return m;
}

std::string format_bytes(double b) {
  const char* units[] = {"B", "kB", "MB", "GB", "TB", "PB", "EB"};
  int u = 0;
  while (b >= 1000 && u < 6) {
    b /= 1000;
    ++u;
  }
  char s[32];
  std::snprintf(s, sizeof s, b < 10 ? "%.2f %s" : b < 100 ? "%.1f %s" : "%.0f %s", b, units[u]);
  return s;
}

std::string MemoryEstimate::describe() const {
  char n[32];
  std::snprintf(n, sizeof n, "%.3g", particles);
  std::string s = "~" + std::string(n) + " particles: engine " + format_bytes(engine_bytes) + " (300 B each)";
  if (analysis_bytes > 0) s += " + streamline analysis " + format_bytes(analysis_bytes);
  s += " + frames " + format_bytes(frame_bytes);
  if (solid_bytes > 0) s += " + solid level sets " + format_bytes(solid_bytes);
  return s + " = " + format_bytes(total_bytes());
}

double available_memory_bytes() {
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGE_SIZE);
  double bytes = pages > 0 && page > 0 ? static_cast<double>(pages) * static_cast<double>(page) : 0.0;
  // A container's limit (cgroup v2), if set, is what the OOM killer enforces.
  std::ifstream cg("/sys/fs/cgroup/memory.max");
  std::string v;
  if (cg >> v && v != "max") {
    char* end = nullptr;
    const double limit = std::strtod(v.c_str(), &end);
    if (end && *end == '\0' && limit > 0 && (bytes == 0 || limit < bytes)) bytes = limit;
  }
  return bytes > 0 ? bytes : 4e9;  // unknown: assume a small machine
}

double default_memory_budget_bytes() { return 0.5 * available_memory_bytes(); }

double parse_memory_budget(const std::string& text, const std::string& what) {
  const std::string expected = "; expected a size such as 8G, 500M, 1.5GiB, 123456789 (bytes) or 40% (of " +
                               format_bytes(available_memory_bytes()) + " memory)";
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end == text.c_str() || !std::isfinite(v) || !(v > 0)) fail(what, ": found '", text, "'", expected);
  std::string unit(end);
  for (char& c : unit) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  double f = 0;
  if (unit.empty() || unit == "b") f = 1;
  else if (unit == "%") return v / 100 * available_memory_bytes();
  else if (unit == "k" || unit == "kb") f = 1e3;
  else if (unit == "m" || unit == "mb") f = 1e6;
  else if (unit == "g" || unit == "gb") f = 1e9;
  else if (unit == "t" || unit == "tb") f = 1e12;
  else if (unit == "kib") f = 1024.0;
  else if (unit == "mib") f = 1024.0 * 1024;
  else if (unit == "gib") f = 1024.0 * 1024 * 1024;
  else if (unit == "tib") f = 1024.0 * 1024 * 1024 * 1024;
  else fail(what, ": found '", text, "' (unknown unit '", end, "')", expected);
  return v * f;
}

void check_memory_budget(const Scene& scene, const MemoryEstimate& e, double budget, const std::string& source) {
  if (e.total_bytes() <= budget) return;
  fail(scene.file.string(), ": ", e.driver, ": the run would need ", e.describe(),
       " (estimated before seeding); expected at most the memory budget of ", format_bytes(budget), " (", source,
       "): coarsen /liquid/particle_spacing, lower the fill, or raise the budget with --memory-budget");
}

void check_memory_budget(const std::string& what, const MemoryEstimate& e, double budget, const std::string& source,
                         const std::string& hint) {
  if (e.total_bytes() <= budget) return;
  fail(what, ": the run would need ", e.describe(), " (estimated before seeding); expected at most the memory budget of ",
       format_bytes(budget), " (", source, ")", hint.empty() ? std::string() : ": " + hint);
}


}  // namespace decant::io
