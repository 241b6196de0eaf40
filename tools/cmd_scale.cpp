// `decant scale`: the scaling study of issue 8 on the reference dam break
// (`decant bench dambreak`) or, with --scene, on a pour: particle counts log-spaced from
// --min-particles to --max-particles, times thread counts (1 to the cores present, or
// --threads-list).
//
// On a pour (--scene FILE): the scene's liquid seeded with each particle count (its
// /liquid/particle_count; the spacing and voxel follow from the fill), simulated along the
// first --steps steps of --trajectory (default: the scene's two-pass initialization Q_C2,
// computed once and written to DIR/trajectory.csv) by the planning loop's own pass
// (planner::simulate_pass, with its streamline analysis beside the steps, as in a plan).
// Per step: the engine's StepStats (wall time, substeps, pressure iterations, active
// voxels); the engine state's bytes are not visible through the pass, so that column is
// empty for a pour.
//
// Every point is its own child process (this executable, `--threads T bench dambreak
// --voxel V --json`), so that its peak RSS is its own and oneTBB's thread cap is set once
// per process. Points run interleaved (for each particle count: repeat r, each thread
// count) so that a change in the machine's load hits all thread counts alike; each
// figure is the median over --repeats runs. Parallel efficiency is reported three ways:
// from the medians (t1 / (T tT)); paired (the median of that ratio within each repeat);
// and with --per-core, against the capacity of the cores measured one by one (a 1-thread
// run pinned to each core per particle count, `decant --cpus K`): on a machine whose cores
// differ in speed, the classical figure charges the slower core to the parallel code.
// With --concurrent, also against what the cores give when they are all busy at once: one
// 1-thread run pinned to each core, all started together (independent processes: no data
// shared, nothing to synchronise), t_conc = 1 / sum(1 / t_core): no parallel code can beat
// that on the machine, so t1 / (T t_conc) is the best classical efficiency the machine
// allowed in those seconds. On this project's VM two such runs slowed each other from
// 28.8 / 41.2 ms alone to 43.4 / 42.3 ms together (dam break, 1e5 particles).
//
// Outputs in --out: scale.csv (one row per point), scale_time.png (ms per step against
// particles, log-log, one line per thread count, with a linear reference) and
// scale_memory.png (peak-RSS and engine-state bytes per particle); a JSON summary on
// stdout with the three checks (time grows no faster than linearly, memory per
// particle falls or stays flat, parallel efficiency on 2 threads >= 85% from 10^5 up).
#include <tbb/info.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>
#include <sstream>
#include <string>
#include <vector>

#include "io/atomic_file.h"
#include "io/plot.h"
#include "io/scene.h"
#include "io/scene_to_liquid.h"
#include "io/scene_to_problem.h"
#include "io/trajectory_io.h"
#include "kernels/error.h"
#include "planner/initialization.h"
#include "planner/planning_loop.h"
#include "tools/cli.h"
#include "tools/measure.h"
#include "tools/plan_run.h"

namespace decant::cli {
namespace {

struct ScaleOptions {
  double min_particles = 1e4;
  double max_particles = 1e6;
  int points = 5;
  std::vector<int> threads;  // empty: 1 .. the cores present
  int steps = 10;
  int repeats = 3;
  double viscosity = 0.0;    // Pa s; 0: inviscid (issue 3's figures are without viscosity)
  std::string out = "scale.out";
  std::string scene;         // a pour instead of the dam break
  std::string trajectory;    // with --scene: its CSV (default: the initialization's Q_C2)
  double point = 0;          // internal: run one pour point (this many particles) here
  bool per_core = false;     // also 1-thread runs pinned to each core (--per-core)
  bool concurrent = false;   // also those runs all at once (--concurrent; implies --per-core)
};

// The dam break seeds 8 particles per voxel in two blocks of 0.421875 m^3 in total each:
// N ~ 8 * 0.84375 / h^3 = 6.75 / h^3 (104 966 at h = 0.04 m after discretization).
double voxel_for(double particles) { return std::cbrt(6.75 / particles); }

// A started child: its command and its output pipe.
struct Child {
  std::string cmd;
  FILE* pipe = nullptr;
};

Child start_point(const std::filesystem::path& exe, int threads, int core, double voxel, int steps,
                  double viscosity, const ScaleOptions& o, double particles, const std::filesystem::path& trajectory) {
  std::ostringstream cmd;
  cmd.precision(17);
  cmd << '"' << exe.string() << '"';
  if (core >= 0) cmd << " --cpus " << core;
  if (o.scene.empty())
    cmd << " --quiet --threads " << threads << " bench dambreak --voxel " << voxel
        << " --steps " << steps << " --viscosity " << viscosity << " --json";
  else
    cmd << " --quiet --threads " << threads << " scale --scene \"" << o.scene
        << "\" --trajectory \"" << trajectory.string() << "\" --point " << particles << " --steps " << steps;
  spdlog::debug("scale: {}", cmd.str());
  Child c{cmd.str(), popen(cmd.str().c_str(), "r")};
  DECANT_CHECK(c.pipe != nullptr, "decant scale: could not start '", c.cmd, "'");
  return c;
}

// Reads a started child's output to its end and returns its JSON object.
nlohmann::json finish_point(Child& c) {
  std::string out;
  std::array<char, 4096> buf{};
  while (std::size_t n = std::fread(buf.data(), 1, buf.size(), c.pipe)) out.append(buf.data(), n);
  const int status = pclose(c.pipe);
  c.pipe = nullptr;
  DECANT_CHECK(status == 0, "decant scale: '", c.cmd, "' failed (status ", status, "): ", out);
  const auto line = out.find('{');
  DECANT_CHECK(line != std::string::npos, "decant scale: '", c.cmd, "' printed no JSON: ", out);
  return nlohmann::json::parse(out.substr(line));
}

// Runs one point in a child process and returns its `bench dambreak --json` object, plus
// "cpu_seconds": the child's CPU time (whole run, set-up included), a figure that a loaded
// machine inflates far less than wall time.
nlohmann::json run_point(const std::filesystem::path& exe, int threads, int core, double voxel, int steps,
                         double viscosity, const ScaleOptions& o, double particles,
                         const std::filesystem::path& trajectory) {
  const double cpu0 = children_cpu_seconds();
  Child c = start_point(exe, threads, core, voxel, steps, viscosity, o, particles, trajectory);
  nlohmann::json j = finish_point(c);
  j["cpu_seconds"] = children_cpu_seconds() - cpu0;
  return j;
}

// The same pinned 1-thread point on every core in `cores` at once (--concurrent): their
// JSON objects, each with "cpu_seconds" the group's CPU time over its size (their shares
// are not told apart). They start within milliseconds of each other and run the same
// steps; on cores of unequal speed the slower one's last steps run alone, which its
// median over the steps mostly leaves out.
std::vector<nlohmann::json> run_concurrent(const std::filesystem::path& exe, const std::vector<int>& cores,
                                           double voxel, int steps, double viscosity, const ScaleOptions& o,
                                           double particles, const std::filesystem::path& trajectory) {
  const double cpu0 = children_cpu_seconds();
  std::vector<Child> children;
  std::vector<nlohmann::json> out;
  try {
    for (int c : cores) children.push_back(start_point(exe, 1, c, voxel, steps, viscosity, o, particles, trajectory));
    for (Child& c : children) out.push_back(finish_point(c));
  } catch (...) {
    for (Child& c : children)
      if (c.pipe) pclose(c.pipe);  // waits for it: no child outlives the study
    throw;
  }
  const double share = (children_cpu_seconds() - cpu0) / static_cast<double>(cores.size());
  for (auto& j : out) j["cpu_seconds"] = share;
  return out;
}

struct Point {
  double target = 0;  // requested particle count
  double voxel = 0;
  int threads = 1;
  int core = -1;      // >= 0: a 1-thread run pinned to this logical CPU (--per-core)
  bool concurrent = false;  // with core: run at the same time as the other cores' (--concurrent)
  std::vector<nlohmann::json> runs;
  std::vector<double> loads;
  // medians
  double particles = 0, ms = 0, ms_min = 0, ms_max = 0, us = 0, substeps = 0, iterations = 0, tolerance = 0,
         active = 0, rss = 0, state_bpp = 0, efficiency = std::nan(""), load = 0, cpu = 0,
         cpu_efficiency = std::nan(""), paired_efficiency = std::nan(""), capacity_efficiency = std::nan(""),
         concurrent_efficiency = std::nan(""), machine_ceiling = std::nan("");
  std::vector<double> runs_ms;  // each run's median ms per step, in run order
};

void summarize(Point& p) {
  std::vector<double> ms, us, sub, it, act, rss, sbpp, cpu;
  for (const auto& j : p.runs) {
    ms.push_back(j["ms_per_step"].get<double>());
    us.push_back(j["us_per_particle_step"].get<double>());
    sub.push_back(j["substeps"].get<double>());
    it.push_back(j["pressure_iterations"].get<double>());
    act.push_back(j["active_voxels"].get<double>());
    rss.push_back(j["peak_rss_bytes"].get<double>());
    sbpp.push_back(j["state_bytes_per_particle"].is_number() ? j["state_bytes_per_particle"].get<double>() : std::nan(""));
    cpu.push_back(j["cpu_seconds"].get<double>());
  }
  p.particles = p.runs.front()["particles"].get<double>();
  p.tolerance = p.runs.front()["tolerance"].get<double>();
  p.runs_ms = ms;
  p.ms = median(ms);
  p.ms_min = *std::min_element(ms.begin(), ms.end());
  p.ms_max = *std::max_element(ms.begin(), ms.end());
  p.us = median(us);
  p.substeps = median(sub);
  p.iterations = median(it);
  p.active = median(act);
  p.rss = median(rss);
  p.state_bpp = std::isfinite(sbpp.front()) ? median(sbpp) : std::nan("");
  if (p.runs.front().contains("voxel")) p.voxel = p.runs.front()["voxel"].get<double>();
  p.load = median(p.loads);
  p.cpu = median(cpu);
}

// Largest log-log slope of y against x between successive points (1: linear growth).
double max_slope(const std::vector<double>& x, const std::vector<double>& y) {
  double s = -1e30;
  for (std::size_t i = 1; i < x.size(); ++i)
    s = std::max(s, std::log(y[i] / y[i - 1]) / std::log(x[i] / x[i - 1]));
  return s;
}
// Least-squares log-log slope over all points.
double fit_slope(const std::vector<double>& x, const std::vector<double>& y) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  const double n = static_cast<double>(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double lx = std::log(x[i]), ly = std::log(y[i]);
    sx += lx, sy += ly, sxx += lx * lx, sxy += lx * ly;
  }
  return (n * sxy - sx * sy) / (n * sxx - sx * sx);
}

// One point of a pour (the child's side of --scene): its JSON, with the keys of
// `bench dambreak --json` that the study reads.
int run_pour_point(const ScaleOptions& o) {
  io::Scene scene = io::load_scene(o.scene);
  scene.liquid.particle_spacing = 0;
  scene.liquid.particle_count = std::max(1L, std::lround(o.point));
  const planner::PouringProblem problem = io::scene_to_problem(scene);
  const planner::LiquidSetup liquid = io::scene_to_liquid(scene);
  planner::Trajectory q = io::read_trajectory_csv(o.trajectory);
  if (q.steps() < o.steps + 1) fail(o.trajectory, ": ", q.steps(), " rows; ", o.steps, " steps need ", o.steps + 1);
  q.q = Eigen::MatrixXd(q.q.topRows(o.steps + 1));
  q.dt = scene.time.dt;
  planner::LoopOptions lo = loop_options_from_scene(scene);
  std::vector<double> ms, sub, it, act;
  lo.on_frame = [&](int, const engine::Frame& f) {
    if (f.step == 0) return;  // medians over the steps after the first, as `bench dambreak`
    ms.push_back(f.stats.seconds * 1e3);
    sub.push_back(f.stats.substeps);
    it.push_back(f.stats.pressure_iterations);
    act.push_back(static_cast<double>(f.stats.active_voxels));
  };
  planner::simulate_pass(problem, liquid, q, lo, nullptr, "scale point");
  const double n = static_cast<double>(liquid.particles.size());
  nlohmann::json j;
  j["particles"] = liquid.particles.size();
  j["voxel"] = liquid.model->voxel_size;
  j["ms_per_step"] = median(ms);
  j["us_per_particle_step"] = median(ms) * 1e3 / n;
  j["substeps"] = median(sub);
  j["pressure_iterations"] = median(it);
  j["tolerance"] = liquid.model->pressure_tolerance;
  j["active_voxels"] = median(act);
  j["peak_rss_bytes"] = peak_rss_bytes();
  j["state_bytes_per_particle"] = nullptr;  // not visible through the pass
  std::cout << j.dump() << std::endl;
  return kExitOk;
}

int run_scale(const ScaleOptions& o) {
  if (o.point > 0) {
    DECANT_CHECK(!o.scene.empty() && !o.trajectory.empty(), "decant scale --point: needs --scene and --trajectory");
    return run_pour_point(o);
  }
  DECANT_CHECK(o.min_particles > 0 && o.max_particles >= o.min_particles,
               "decant scale: expected 0 < --min-particles <= --max-particles, got ", o.min_particles, " and ",
               o.max_particles);
  std::vector<int> threads = o.threads;
  if (threads.empty())
    for (int t = 1; t <= tbb::info::default_concurrency(); ++t) threads.push_back(t);
  std::sort(threads.begin(), threads.end());
  threads.erase(std::unique(threads.begin(), threads.end()), threads.end());
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe");
  const std::filesystem::path dir(o.out);
  io::ensure_directory(dir);
  std::filesystem::path trajectory = o.trajectory;
  std::string what = "Dam break";
  double viscosity = o.viscosity;
  if (!o.scene.empty()) {
    const io::Scene scene = io::load_scene(o.scene);  // a bad scene fails here, before any child
    what = scene.name;
    viscosity = scene.liquid.viscosity;  // a pour has its scene's liquid (--viscosity is the dam break's)
    if (trajectory.empty()) {
      spdlog::info("decant scale: the two-pass initialization of {} (the first {} steps of its Q_C2 are simulated)",
                   o.scene, o.steps);
      const planner::InitializationResult init = planner::initialize(io::scene_to_problem(scene));
      if (!init.feasible) fail("decant scale: the initialization of ", o.scene, " is infeasible: ", init.infeasible);
      trajectory = dir / "trajectory.csv";
      io::write_trajectory_csv(trajectory, init.q_c2);
    }
    trajectory = std::filesystem::absolute(trajectory);
  }

  // --per-core: the logical CPUs this process may run on, one pinned 1-thread point each.
  std::vector<int> cores;
  if (o.per_core || o.concurrent) {
    cores = allowed_cpus();
    DECANT_CHECK(!cores.empty(), "decant scale --per-core: could not read the CPU affinity");
  }
  const std::size_t nconc = o.concurrent ? cores.size() : 0;
  // Per particle count: one point per thread count, one per pinned core, then (with
  // --concurrent) one per core of the group run at once.
  const std::size_t stride = threads.size() + cores.size() + nconc;
  const int np = o.max_particles > o.min_particles ? std::max(o.points, 2) : 1;
  std::vector<Point> pts;
  for (int k = 0; k < np; ++k) {
    const double n = np == 1 ? o.min_particles
                             : o.min_particles * std::pow(o.max_particles / o.min_particles, static_cast<double>(k) / (np - 1));
    auto add = [&](int t, int core, bool together) {
      Point p;
      p.target = n;
      p.voxel = voxel_for(n);
      p.threads = t;
      p.core = core;
      p.concurrent = together;
      pts.push_back(p);
    };
    for (int t : threads) add(t, -1, false);
    for (int c : cores) add(1, c, false);
    if (o.concurrent)
      for (int c : cores) add(1, c, true);
  }
  spdlog::info("decant scale: {} particle counts x {} thread counts x {} repeats, {} steps each (load average {:.1f})",
               np, threads.size(), o.repeats, o.steps, load_average());
  for (std::size_t base = 0; base < pts.size(); base += stride)
    for (int r = 0; r < o.repeats; ++r)
      for (std::size_t k = base; k < base + stride; ++k) {
        Point& p = pts[k];
        if (p.concurrent) {  // the group, once, at its first point
          const double load = load_average();
          const std::vector<nlohmann::json> js =
              run_concurrent(exe, cores, p.voxel, o.steps, o.viscosity, o, p.target, trajectory);
          for (std::size_t c = 0; c < nconc; ++c) {
            Point& q = pts[k + c];
            q.loads.push_back(load);
            q.runs.push_back(js[c]);
            spdlog::info("  {:>8.0f} particles, 1 thread on CPU {} beside the other cores, run {}: {:.2f} ms/step",
                         js[c]["particles"].get<double>(), q.core, r + 1, js[c]["ms_per_step"].get<double>());
          }
          k += nconc - 1;
          continue;
        }
        p.loads.push_back(load_average());
        p.runs.push_back(run_point(exe, p.threads, p.core, p.voxel, o.steps, o.viscosity, o, p.target, trajectory));
        spdlog::info("  {:>8.0f} particles, {} thread(s){}, run {}: {:.2f} ms/step", p.runs.back()["particles"].get<double>(),
                     p.threads, p.core >= 0 ? fmt::format(" on CPU {}", p.core) : "", r + 1,
                     p.runs.back()["ms_per_step"].get<double>());
      }
  for (Point& p : pts) summarize(p);
  for (std::size_t base = 0; base < pts.size(); base += stride) {
    // Parallel efficiency E(T) = t(1) / (T t(T)) at the same particle count (needs a
    // 1-thread run), from the medians; `paired`: the median over the repeats of the same
    // ratio within each repeat, whose runs follow each other within seconds, so that a
    // change of the machine's speed between repeats (on this project's VM the same run
    // varied 25-37 ms per step from minute to minute) cancels in each ratio.
    const Point& one = pts[base];
    // With --per-core, the capacity of T threads is that of the T fastest cores, each at
    // its own 1-thread speed: t_cap = 1 / sum(1 / t1_core); capacity efficiency = t_cap /
    // t(T). It equals E(T) when the cores are alike and stays a fair figure when they are
    // not (a VM core shared with a noisy neighbour, or a laptop's big and little cores).
    std::vector<double> core_ms;
    for (std::size_t k = base + threads.size(); k < base + threads.size() + cores.size(); ++k) core_ms.push_back(pts[k].ms);
    std::sort(core_ms.begin(), core_ms.end());
    // --concurrent: t_conc = 1 / sum(1 / t_core) over the group, the cores all busy at once.
    // It applies to T = the group's size (all cores) only.
    double conc_rate = 0;
    for (std::size_t k = base + threads.size() + cores.size(); k < base + stride; ++k) conc_rate += 1 / pts[k].ms;
    for (std::size_t k = base; k < base + threads.size(); ++k) {
      Point& p = pts[k];
      if (!core_ms.empty()) {
        double rate = 0;
        for (std::size_t c = 0; c < core_ms.size() && c < static_cast<std::size_t>(p.threads); ++c) rate += 1 / core_ms[c];
        p.capacity_efficiency = 1 / rate / p.ms;
      }
      if (conc_rate > 0 && static_cast<std::size_t>(p.threads) == nconc) {
        p.concurrent_efficiency = 1 / conc_rate / p.ms;
        if (one.threads == 1) p.machine_ceiling = one.ms * conc_rate / p.threads;
      }
      if (one.threads == 1) {
        std::vector<double> ratio;
        for (std::size_t r = 0; r < p.runs_ms.size() && r < one.runs_ms.size(); ++r)
          ratio.push_back(one.runs_ms[r] / (p.threads * p.runs_ms[r]));
        p.paired_efficiency = median(ratio);
        p.efficiency = one.ms / (p.threads * p.ms);
        // The work inflation of T threads (CPU time of 1 thread over that of T): what the
        // wall-clock efficiency would be on idle cores. On a loaded machine a second thread
        // gets no second core, so the wall figure says little; this one still does.
        p.cpu_efficiency = one.cpu / p.cpu;
      }
    }
  }

  // CSV.
  io::write_file_atomically(dir / "scale.csv", [&](std::ostream& f) {
    f << "particles,voxel_m,threads,steps,repeats,ms_per_step,ms_per_step_min,ms_per_step_max,us_per_particle_step,"
         "substeps,pressure_iterations,pressure_tolerance,active_voxels,peak_rss_bytes,rss_bytes_per_particle,"
         "state_bytes_per_particle,parallel_efficiency,load_average,child_cpu_seconds,cpu_efficiency,cpu,"
         "parallel_efficiency_paired,capacity_efficiency,concurrent,concurrent_capacity_efficiency,"
         "machine_ceiling_efficiency\n";
    f.precision(6);
    for (const Point& p : pts) {
      f << static_cast<long>(p.particles) << ',' << p.voxel << ',' << p.threads << ',' << o.steps << ',' << o.repeats
        << ',' << p.ms << ',' << p.ms_min << ',' << p.ms_max << ',' << p.us << ',' << p.substeps << ','
        << p.iterations << ',' << p.tolerance << ',' << static_cast<long>(p.active) << ','
        << static_cast<long>(p.rss) << ',' << p.rss / p.particles << ',' << p.state_bpp << ',' << p.efficiency
        << ',' << p.load << ',' << p.cpu << ',' << p.cpu_efficiency << ',';
      if (p.core >= 0) f << p.core;  // empty: not pinned
      f << ',' << p.paired_efficiency << ',' << p.capacity_efficiency << ',' << (p.concurrent ? 1 : 0) << ','
        << p.concurrent_efficiency << ',' << p.machine_ceiling << '\n';
    }
  });

  // Plots and checks, one series per thread count.
  io::Plot time_plot, mem_plot;
  time_plot.title = what + ": time per step (pressure tolerance 1e-5)";
  time_plot.x = {"particles", true};
  time_plot.y = {"ms per step (median)", true};
  time_plot.legend = io::LegendPlace::top_left;
  mem_plot.title = what + ": memory per particle";
  mem_plot.x = {"particles", true};
  mem_plot.y = {"bytes per particle", true};
  nlohmann::json checks = nlohmann::json::object();
  double worst_time_slope = -1e30, worst_mem_slope = -1e30, worst_eff = 1e30, worst_paired = 1e30,
         worst_capacity = 1e30, worst_concurrent = 1e30, worst_ceiling = 1e30;
  for (std::size_t ti = 0; ti < threads.size(); ++ti) {
    std::vector<double> x, ms, rss, st;
    for (std::size_t k = ti; k < pts.size(); k += stride) {
      x.push_back(pts[k].particles);
      ms.push_back(pts[k].ms);
      rss.push_back(pts[k].rss / pts[k].particles);
      st.push_back(pts[k].state_bpp);
      // The point asked for 10^5 counts as 10^5 although the seeding's discretisation gives
      // the dam break 99,817 particles there (a filter on the seeded count dropped it).
      if (threads[ti] == 2 && pts[k].target >= 1e5 * (1 - 1e-9) && std::isfinite(pts[k].efficiency)) {
        worst_eff = std::min(worst_eff, pts[k].efficiency);
        worst_paired = std::min(worst_paired, pts[k].paired_efficiency);
        if (std::isfinite(pts[k].capacity_efficiency)) worst_capacity = std::min(worst_capacity, pts[k].capacity_efficiency);
        if (std::isfinite(pts[k].concurrent_efficiency)) {
          worst_concurrent = std::min(worst_concurrent, pts[k].concurrent_efficiency);
          worst_ceiling = std::min(worst_ceiling, pts[k].machine_ceiling);
        }
      }
    }
    const std::string label = std::to_string(threads[ti]) + (threads[ti] == 1 ? " thread" : " threads");
    time_plot.series.push_back({label, x, ms});
    mem_plot.series.push_back({"peak RSS, " + label, x, rss});
    if (o.scene.empty()) mem_plot.series.push_back({"engine state, " + label, x, st});
    if (x.size() >= 2) {
      nlohmann::json c;
      c["time_slope_max"] = max_slope(x, ms);
      c["time_slope_fit"] = fit_slope(x, ms);
      c["rss_per_particle_slope_max"] = max_slope(x, rss);
      if (o.scene.empty()) c["state_per_particle_slope_max"] = max_slope(x, st);  // a pour: not measured
      checks[label] = c;
      worst_time_slope = std::max(worst_time_slope, c["time_slope_fit"].get<double>());
      worst_mem_slope = std::max(worst_mem_slope, fit_slope(x, o.scene.empty() ? st : rss));
    }
  }
  if (!pts.empty() && np >= 2) {
    std::vector<double> x, y;
    for (std::size_t k = 0; k < pts.size(); k += stride) {
      x.push_back(pts[k].particles);
      y.push_back(pts[0].ms * pts[k].particles / pts[0].particles);
    }
    time_plot.series.push_back({"linear (reference)", x, y, io::Rgba{150, 150, 150, 255}, io::Marker::none});
  }
  io::write_plot_png(dir / "scale_time.png", time_plot);
  io::write_plot_png(dir / "scale_memory.png", mem_plot);

  nlohmann::json j;
  j["csv"] = std::filesystem::absolute(dir / "scale.csv").string();
  j["time_plot"] = std::filesystem::absolute(dir / "scale_time.png").string();
  j["memory_plot"] = std::filesystem::absolute(dir / "scale_memory.png").string();
  j["steps"] = o.steps;
  j["repeats"] = o.repeats;
  j["viscosity"] = viscosity;
  j["study"] = o.scene.empty() ? "dam break" : std::filesystem::absolute(o.scene).string();
  j["points"] = nlohmann::json::array();
  auto finite_or_null = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); };
  for (const Point& p : pts)
    j["points"].push_back({{"particles", static_cast<long>(p.particles)},
                           {"threads", p.threads},
                           {"cpu", p.core >= 0 ? nlohmann::json(p.core) : nlohmann::json()},
                           {"concurrent", p.concurrent},
                           {"concurrent_capacity_efficiency", finite_or_null(p.concurrent_efficiency)},
                           {"machine_ceiling_efficiency", finite_or_null(p.machine_ceiling)},
                           {"runs_ms_per_step", p.runs_ms},
                           {"parallel_efficiency_paired", finite_or_null(p.paired_efficiency)},
                           {"capacity_efficiency", finite_or_null(p.capacity_efficiency)},
                           {"ms_per_step", p.ms},
                           {"us_per_particle_step", p.us},
                           {"pressure_iterations", p.iterations},
                           {"tolerance", p.tolerance},
                           {"peak_rss_bytes", static_cast<long>(p.rss)},
                           {"rss_bytes_per_particle", p.rss / p.particles},
                           {"state_bytes_per_particle", std::isfinite(p.state_bpp) ? nlohmann::json(p.state_bpp) : nlohmann::json()},
                           {"parallel_efficiency", std::isfinite(p.efficiency) ? nlohmann::json(p.efficiency) : nlohmann::json()},
                           {"load_average", p.load},
                           {"child_cpu_seconds", p.cpu},
                           {"cpu_efficiency", std::isfinite(p.cpu_efficiency) ? nlohmann::json(p.cpu_efficiency) : nlohmann::json()}});
  j["checks"] = checks;
  if (worst_time_slope > -1e30) {
    j["time_grows_at_most_linearly"] = worst_time_slope <= 1.05;  // fitted log-log slope (5% for noise)
    // The dam break: the engine state's bytes per particle; a pour: peak RSS per particle.
    j[o.scene.empty() ? "state_memory_per_particle_flat_or_falling" : "rss_memory_per_particle_flat_or_falling"] =
        worst_mem_slope <= 0.05;
  }
  if (worst_eff < 1e30) {
    j["efficiency_2_threads_min_at_1e5_up"] = worst_eff;
    j["efficiency_target_met"] = worst_eff >= 0.85;
    j["paired_efficiency_2_threads_min_at_1e5_up"] = worst_paired;
    if (worst_capacity < 1e30) j["capacity_efficiency_2_threads_min_at_1e5_up"] = worst_capacity;
    if (worst_concurrent < 1e30) {
      j["concurrent_capacity_efficiency_2_threads_min_at_1e5_up"] = worst_concurrent;
      j["machine_ceiling_efficiency_2_threads_min_at_1e5_up"] = worst_ceiling;
    }
  }
  std::cout << j.dump(2) << std::endl;
  return kExitOk;
}

}  // namespace

void add_scale_command(Cli& cli) {
  auto o = std::make_shared<ScaleOptions>();
  CLI::App* app = cli.add("scale", "Scaling study on the dam break or a pour (--scene): time, iterations and memory against particles and threads",
                          [o] { return run_scale(*o); });
  app->add_option("--min-particles", o->min_particles, "Smallest particle count (default 1e4)")
      ->check(CLI::Range(1e3, 1e8));
  app->add_option("--max-particles", o->max_particles, "Largest particle count (default 1e6)")
      ->check(CLI::Range(1e3, 1e8));
  app->add_option("--points", o->points, "Particle counts, log-spaced (default 5)")->check(CLI::Range(1, 50));
  app->add_option("--threads-list", o->threads, "Thread counts (default 1 .. the cores present)")
      ->delimiter(',')
      ->check(CLI::Range(1, 1024));
  app->add_option("--steps", o->steps, "Steps of 1/60 s per run (medians over the steps after the first)")
      ->check(CLI::Range(2, 100000));
  app->add_option("--repeats", o->repeats, "Runs per point (medians)")->check(CLI::Range(1, 100));
  app->add_option("--viscosity", o->viscosity, "Dam break: dynamic viscosity, Pa s (default 0: inviscid; a pour has its scene's)")->check(CLI::Range(0.0, 1e5));
  app->add_option("--out", o->out, "Output folder (scale.csv, scale_time.png, scale_memory.png)");
  app->add_option("--scene", o->scene, "A pour instead of the dam break: its liquid at each particle count")
      ->check(CLI::ExistingFile);
  app->add_option("--trajectory", o->trajectory, "With --scene: the trajectory CSV (default: the initialization's Q_C2)")
      ->check(CLI::ExistingFile);
  app->add_flag("--per-core", o->per_core,
                "Also a 1-thread run pinned to each core per particle count: each core's speed and the capacity efficiency");
  app->add_flag("--concurrent", o->concurrent,
                "Also the pinned 1-thread runs on all cores at once, per particle count: the capacity of the cores all busy "
                "(implies --per-core)");
  app->add_option("--point", o->point, "Internal: one pour point with this many particles, in this process")
      ->check(CLI::Range(1.0, 1e8))
      ->group("");
}

}  // namespace decant::cli
