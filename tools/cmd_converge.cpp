// `decant converge`: the paper's Figure 12 — grid convergence of one pour (left) and the
// count of particles with a free-flight stage S2 against the particle count (right).
//
// The same trajectory (--trajectory, default the scene's two-pass initialization Q_C2) is
// simulated --runs times, the particle spacing halving from run to run (the liquid voxel
// is 2 x the spacing, io/scene_to_liquid.h, so the resolution doubles: 8x the particles
// each time; the finest run dominates the cost). Every --frame-every steps each run's
// liquid surface is built with OpenVDB's own tools: tools::ParticlesToLevelSet (a sphere of
// radius --radius-factor x spacing per particle, on a grid of voxel spacing / 2), then
// tools::volumeToMesh. Per-frame analysis, not the simulation's hot path.
//
// Distance of run r to the finest run F at a frame: the symmetric mean surface distance
// ½ (mean over r's mesh vertices of the distance to F's surface + mean over F's vertices of
// the distance to r's), distances from tools::ClosestSurfacePoint (to the closest of the
// surface samples it extracts, one per surface voxel: a floor of about half a voxel of the
// surface searched). The mean over frames is each run's distance; first-order
// convergence (error ∝ spacing) makes successive ratios D(r+1)/D(r) near 0.5 — against a
// finest run that itself carries error, first order gives (2^m − 1)/(2^(m+1) − 1) for the
// m-th run below the finest (0.47, 0.43, 0.33 for five runs); both are in the summary.
//
// Figure 12 right comes from the same passes: the streamline analysis of every pass
// (planner::simulate_pass, the planner's own) counts the particles whose streamline fits
// a quadratic within ε (a valid S2), reported against the particle count.
//
// Outputs in --out: converge.csv (run, spacing, particles, frame, time, distances),
// converge.png (distance to the finest against time, one line per run, log y),
// streamlines.csv and streamlines.png (valid S2 against particles, log-log, with the
// paper's "half of the particles" line), and a JSON summary on stdout.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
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
#include "tools/interrupt.h"
#include "tools/plan_run.h"
#include "tools/progress.h"
#include "tools/surface_distance.h"

#ifndef DECANT_CONVERGE_SCENE
#define DECANT_CONVERGE_SCENE "tests/data/scenes/small_pour.json"
#endif

namespace decant::cli {
namespace fs = std::filesystem;
namespace {

struct ConvergeOptions {
  std::string scene = DECANT_CONVERGE_SCENE;
  std::string trajectory;           // CSV (io/trajectory_io.h); empty: the initialization's Q_C2
  int runs = 5;
  double finest_spacing = 0.00125;  // m; run r (0 = coarsest) has finest x 2^(runs-1-r)
  int frame_every = 5;              // steps between surfaces
  double radius_factor = 1.0;       // particle sphere radius / spacing
  std::string out = "converge.out";
};

// The particle positions of one frame (kept until the pass ends).
struct FrameCopy {
  int step = 0;
  double time = 0;
  std::vector<kernels::Vec3f> position;
};

struct Run {
  double spacing = 0, voxel = 0;
  std::size_t particles = 0, valid_streamlines = 0;
  double seconds = 0, surface_seconds = 0;
  std::vector<FrameCopy> frames;
  std::vector<LiquidSurface> surfaces;  // per frame
};

io::Scene with_spacing(io::Scene scene, double spacing) {
  scene.liquid.particle_count = 0;
  scene.liquid.particle_spacing = spacing;
  return scene;
}

int run_converge(const ConvergeOptions& o, const Globals& g) {
  const fs::path file(o.scene);
  const fs::path dir(o.out);
  std::atomic<bool>& interrupted = install_interrupt_flag();

  std::vector<Run> runs(static_cast<std::size_t>(o.runs));
  for (int r = 0; r < o.runs; ++r) runs[r].spacing = o.finest_spacing * std::ldexp(1.0, o.runs - 1 - r);

  // The pour: one trajectory for every run (the problem does not depend on the spacing).
  const io::Scene loaded = io::load_scene(file);  // containers analysed once
  const io::Scene base = with_spacing(loaded, runs.front().spacing);
  const planner::PouringProblem problem = io::scene_to_problem(base);
  planner::Trajectory q;
  if (!o.trajectory.empty()) {
    q = io::read_trajectory_csv(o.trajectory);
    if (q.steps() != problem.steps())
      fail("converge: --trajectory ", o.trajectory, " has ", q.steps(), " rows; the scene ", file.string(),
           " gives N = ", problem.steps());
  } else {
    spdlog::info("converge: the two-pass initialization of {} (its Q_C2 is the pour)", file.string());
    planner::InitializationResult init = planner::initialize(problem);
    if (!init.feasible) fail("converge: the initialization of ", file.string(), " is infeasible: ", init.infeasible);
    q = init.q_c2;
  }
  io::ensure_directory(dir);
  io::write_trajectory_csv(dir / "trajectory.csv", q);

  Progress progress(!g.quiet);
  for (int r = 0; r < o.runs; ++r) {
    Run& run = runs[r];
    const io::Scene scene = with_spacing(loaded, run.spacing);
    const planner::LiquidSetup liquid = io::scene_to_liquid(scene);
    run.voxel = liquid.model->voxel_size;
    run.particles = liquid.particles.size();
    planner::LoopOptions lo = loop_options_from_scene(scene);
    lo.cancel = &interrupted;
    const std::string label = "run " + std::to_string(r + 1) + "/" + std::to_string(o.runs) + " (" +
                              std::to_string(run.particles) + " particles)";
    bool begun = false;
    lo.progress = [&](const planner::PassProgress& p) {
      if (!begun) progress.begin(label, std::max(1L, p.total));
      begun = true;
      progress.update(p.done);
    };
    std::mutex m;
    lo.on_frame = [&](int, const engine::Frame& f) {
      if ((f.step + 1) % o.frame_every != 0) return;
      std::lock_guard lock(m);
      run.frames.push_back({f.step, f.time, f.position});
    };
    spdlog::info("converge: run {}: spacing {:.3f} mm, voxel {:.3f} mm, {} particles", r + 1, 1e3 * run.spacing,
                 1e3 * run.voxel, run.particles);
    const auto t0 = std::chrono::steady_clock::now();
    planner::PassResult pass;
    try {
      pass = planner::simulate_pass(problem, liquid, q, lo, nullptr, label);
    } catch (const Cancelled& e) {
      progress.end();
      spdlog::warn("converge: {}", e.what());
      return 130;
    }
    progress.end();
    run.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    run.valid_streamlines = pass.valid_streamlines;
    std::sort(run.frames.begin(), run.frames.end(), [](const FrameCopy& a, const FrameCopy& b) { return a.step < b.step; });
    const auto t1 = std::chrono::steady_clock::now();
    for (FrameCopy& f : run.frames) {
      run.surfaces.push_back(liquid_surface(f.position, o.radius_factor * run.spacing, 0.5 * run.spacing));
      f.position = {};
      f.position.shrink_to_fit();
    }
    run.surface_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
    spdlog::info("converge: run {}: pass {:.1f} s, {} surfaces in {:.1f} s, {} particles with a valid S2", r + 1,
                 run.seconds, run.surfaces.size(), run.surface_seconds, run.valid_streamlines);
  }

  // Distances to the finest run, per frame.
  const Run& finest = runs.back();
  const std::size_t frames = finest.frames.size();
  for (const Run& run : runs)
    DECANT_CHECK(run.frames.size() == frames, "converge: runs differ in their frame count");
  std::vector<std::vector<double>> forward(runs.size()), backward(runs.size()), sym(runs.size());
  for (std::size_t r = 0; r + 1 < runs.size(); ++r)
    for (std::size_t f = 0; f < frames; ++f) {
      const double a = mean_distance_to(runs[r].surfaces[f].vertices, finest.surfaces[f]);
      const double b = mean_distance_to(finest.surfaces[f].vertices, runs[r].surfaces[f]);
      forward[r].push_back(a);
      backward[r].push_back(b);
      sym[r].push_back(0.5 * (a + b));
    }
  // Per run: the mean over the frames where every run has a surface.
  std::vector<bool> usable(frames, true);
  for (std::size_t r = 0; r + 1 < runs.size(); ++r)
    for (std::size_t f = 0; f < frames; ++f) usable[f] = usable[f] && std::isfinite(sym[r][f]);
  std::vector<double> mean(runs.size(), 0.0);
  std::size_t used = 0;
  for (std::size_t f = 0; f < frames; ++f) used += usable[f];
  for (std::size_t r = 0; r + 1 < runs.size(); ++r) {
    double s = 0;
    for (std::size_t f = 0; f < frames; ++f)
      if (usable[f]) s += sym[r][f];
    mean[r] = used ? s / static_cast<double>(used) : std::nan("");
  }

  io::write_file_atomically(dir / "converge.csv", [&](std::ostream& out) {
    out << "run,particle_spacing_m,voxel_m,particles,frame_step,time_s,vertices,distance_to_finest_m,"
           "forward_m,backward_m\n";
    out.precision(8);
    for (std::size_t r = 0; r < runs.size(); ++r)
      for (std::size_t f = 0; f < frames; ++f) {
        out << r + 1 << ',' << runs[r].spacing << ',' << runs[r].voxel << ',' << runs[r].particles << ','
            << runs[r].frames[f].step + 1 << ',' << runs[r].frames[f].time << ',' << runs[r].surfaces[f].vertices.size()
            << ',';
        if (r + 1 < runs.size())
          out << sym[r][f] << ',' << forward[r][f] << ',' << backward[r][f] << '\n';
        else
          out << "0,0,0\n";
      }
  });
  io::write_file_atomically(dir / "streamlines.csv", [&](std::ostream& out) {
    out << "run,particle_spacing_m,particles,valid_streamlines,fraction\n";
    out.precision(8);
    for (std::size_t r = 0; r < runs.size(); ++r)
      out << r + 1 << ',' << runs[r].spacing << ',' << runs[r].particles << ',' << runs[r].valid_streamlines << ','
          << static_cast<double>(runs[r].valid_streamlines) / static_cast<double>(std::max<std::size_t>(1, runs[r].particles))
          << '\n';
  });

  io::Plot dplot;
  dplot.title = "Surface distance to the finest run (" + std::to_string(finest.particles) + " particles)";
  dplot.legend = io::LegendPlace::top_left;
  dplot.x = io::PlotAxis("time (s)");
  dplot.y = io::PlotAxis("mean surface distance (m)", true);
  for (std::size_t r = 0; r + 1 < runs.size(); ++r) {
    std::vector<double> t;
    for (const FrameCopy& f : runs[r].frames) t.push_back(f.time);
    char label[96];
    std::snprintf(label, sizeof label, "spacing %.3g mm (%zu particles)", 1e3 * runs[r].spacing, runs[r].particles);
    dplot.series.push_back({label, t, sym[r]});
  }
  if (!dplot.series.empty()) io::write_plot_png(dir / "converge.png", dplot);

  io::Plot splot;
  splot.title = "Particles with a valid S2 (streamline fits a quadratic)";
  splot.x = io::PlotAxis("particles", true);
  splot.y = io::PlotAxis("particles with a valid S2", true);
  splot.legend = io::LegendPlace::top_left;
  std::vector<double> n, v, half;
  for (const Run& run : runs) {
    n.push_back(static_cast<double>(run.particles));
    v.push_back(static_cast<double>(run.valid_streamlines));
    half.push_back(0.5 * static_cast<double>(run.particles));
  }
  splot.series.push_back({"valid S2", n, v});
  splot.series.push_back({"half of the particles", n, half, io::Rgba{150, 150, 150, 255}, io::Marker::none});
  io::write_plot_png(dir / "streamlines.png", splot);

  auto num = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(); };
  nlohmann::json j;
  j["scene"] = fs::absolute(file).string();
  j["trajectory"] = o.trajectory.empty() ? "initialization Q_C2" : o.trajectory;
  j["frame_every"] = o.frame_every;
  j["frames"] = frames;
  j["frames_used"] = used;
  j["radius_factor"] = o.radius_factor;
  j["runs"] = nlohmann::json::array();
  for (std::size_t r = 0; r < runs.size(); ++r)
    j["runs"].push_back({{"run", r + 1},
                         {"particle_spacing_m", runs[r].spacing},
                         {"voxel_m", runs[r].voxel},
                         {"particles", runs[r].particles},
                         {"valid_streamlines", runs[r].valid_streamlines},
                         {"valid_fraction", static_cast<double>(runs[r].valid_streamlines) /
                                                static_cast<double>(std::max<std::size_t>(1, runs[r].particles))},
                         {"pass_seconds", runs[r].seconds},
                         {"surface_seconds", runs[r].surface_seconds},
                         {"mean_distance_to_finest_m", r + 1 < runs.size() ? num(mean[r]) : nlohmann::json(0.0)}});
  nlohmann::json ratios = nlohmann::json::array(), expected = nlohmann::json::array();
  for (std::size_t r = 0; r + 2 < runs.size(); ++r) {
    ratios.push_back(num(mean[r + 1] / mean[r]));
    const double m = static_cast<double>(runs.size() - 2 - r);  // run r+1 is m runs below the finest
    expected.push_back((std::ldexp(1.0, static_cast<int>(m)) - 1) / (std::ldexp(1.0, static_cast<int>(m) + 1) - 1));
  }
  j["ratios"] = ratios;
  j["first_order_ratios_against_finest"] = expected;
  j["csv"] = fs::absolute(dir / "converge.csv").string();
  j["plot"] = fs::absolute(dir / "converge.png").string();
  j["streamlines_csv"] = fs::absolute(dir / "streamlines.csv").string();
  j["streamlines_plot"] = fs::absolute(dir / "streamlines.png").string();
  std::cout << j.dump(2) << std::endl;
  if (used == 0) {
    spdlog::error("converge: no frame where every run has a liquid surface");
    return kExitFailure;
  }
  return kExitOk;
}

}  // namespace

void add_converge_command(Cli& cli) {
  auto o = std::make_shared<ConvergeOptions>();
  const Globals& g = cli.globals();
  CLI::App* app = cli.add("converge",
                          "Grid convergence of one pour (paper Fig. 12): surface distance to the finest run, and "
                          "particles with a valid free-flight stage, over runs halving the particle spacing",
                          [o, &g] { return run_converge(*o, g); });
  app->add_option("--scene", o->scene, "The pour's scene (default: tests/data/scenes/small_pour.json)")
      ->check(CLI::ExistingFile);
  app->add_option("--trajectory", o->trajectory, "Trajectory CSV to simulate (default: the initialization's Q_C2)")
      ->check(CLI::ExistingFile);
  app->add_option("--runs", o->runs, "Runs, halving the spacing each time (default 5)")->check(CLI::Range(2, 8));
  app->add_option("--finest-spacing", o->finest_spacing, "Particle spacing of the finest run, m (default 0.00125)")
      ->check(CLI::Range(1e-4, 0.1));
  app->add_option("--frame-every", o->frame_every, "Steps between surfaces (default 5)")->check(CLI::Range(1, 100000));
  app->add_option("--radius-factor", o->radius_factor, "Particle sphere radius / spacing for the surface (default 1)")
      ->check(CLI::Range(0.75, 4.0));
  app->add_option("--out", o->out, "Output folder: converge.csv/.png, streamlines.csv/.png, trajectory.csv");
}

}  // namespace decant::cli
