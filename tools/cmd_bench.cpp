// `decant bench ...`: benchmarks of the liquid engine. `bench` is a group: each benchmark
// is a sub-subcommand registered in add_bench_command (a later issue adds `bench paper`
// with one more add_benchmark call).
#include <sys/resource.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>
#include <string>
#include <vector>

#include "engine/faults.h"
#include "engine/scenes.h"
#include "engine/simulator.h"
#include "engine/state_hash.h"
#include "io/plan_record_io.h"
#include "kernels/viscosity_solve.h"
#include "tools/cli.h"
#include "tools/measure.h"

namespace decant::cli {
namespace {

// The dam break's JSON reports 0 rather than null for a figure with no steps behind it.
double median_or_zero(std::vector<double> v) { return v.empty() ? 0.0 : median(std::move(v)); }

struct DamBreakOptions {
  double voxel = 0.04;
  double viscosity = 0.001;  // Pa s (issue 4: --viscosity)
  int steps = 60;
  bool json = false;
};

int run_dambreak(const DamBreakOptions& o) {
  engine::SceneSetup scene = engine::dam_break(o.voxel);
  scene.model->viscosity = o.viscosity;
  const std::size_t particles = scene.state.num_particles();
  spdlog::info("dam break: voxel {} m, {} particles, {} steps of {:.4f} s", o.voxel, particles, o.steps,
               scene.model->step_dt);
  engine::Simulator sim(scene.model, std::move(scene.state));
  std::vector<double> ms, us, sub, it, act, res, vit, vres;
  std::array<std::vector<double>, engine::kNodeCount> node_ms;
  std::size_t state_bytes = 0;
  engine::FaultTotals faults;  // over every step, the first included
  for (int i = 0; i < o.steps; ++i) {
    const engine::StepStats& st = sim.step();
    faults.add(st);
    state_bytes = std::max(state_bytes, sim.state().memory_bytes());
    spdlog::debug("step {}: {:.1f} ms, {} substeps, {} pressure iterations (residual {:.2e}), {} viscosity "
                  "iterations (residual {:.2e}), {} active voxels",
                  st.step, st.seconds * 1e3, st.substeps, st.pressure_iterations, st.pressure_residual,
                  st.viscosity_iterations, st.viscosity_residual, st.active_voxels);
    if (i == 0 && o.steps > 1) continue;  // medians over the steps after the first
    ms.push_back(st.seconds * 1e3);
    us.push_back(st.seconds * 1e6 / static_cast<double>(particles));
    sub.push_back(st.substeps);
    it.push_back(st.pressure_iterations);
    res.push_back(st.pressure_residual);
    vit.push_back(st.viscosity_iterations);
    vres.push_back(st.viscosity_residual);
    act.push_back(static_cast<double>(st.active_voxels));
    for (int k = 0; k < engine::kNodeCount; ++k)
      node_ms[static_cast<std::size_t>(k)].push_back(st.node_seconds[static_cast<std::size_t>(k)] * 1e3);
  }
  sim.flush();
  // The particles' bits at the end (engine/state_hash.h): the same for the same --voxel,
  // --steps and --viscosity at any thread count, and across bitwise-equal builds.
  const std::string hash_hex = engine::state_hash_hex(engine::particle_state_hash(sim.state().position, sim.state().velocity));
  nlohmann::json j;
  j["particles"] = particles;
  j["ms_per_step"] = median_or_zero(ms);
  j["us_per_particle_step"] = median_or_zero(us);
  j["substeps"] = median_or_zero(sub);
  j["pressure_iterations"] = median_or_zero(it);
  j["tolerance"] = scene.model->pressure_tolerance;
  j["active_voxels"] = median_or_zero(act);
  j["peak_rss_bytes"] = peak_rss_bytes();
  j["threads"] = static_cast<int>(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
  j["voxel"] = o.voxel;
  j["steps"] = o.steps;
  j["pressure_residual"] = median_or_zero(res);
  j["viscosity"] = scene.model->viscosity;
  j["viscosity_iterations"] = median_or_zero(vit);  // 0: mu = 0, the solve is skipped
  j["viscosity_residual"] = median_or_zero(vres);
  j["viscosity_tolerance"] = scene.model->viscosity_tolerance;
  j["state_bytes_per_particle"] = static_cast<double>(state_bytes) / static_cast<double>(particles);
  j["faults"] = io::faults_to_json(faults);
  j["state_hash"] = hash_hex;
  for (int k = 0; k < engine::kNodeCount; ++k)
    j["node_ms"][engine::node_name(static_cast<engine::Node>(k))] = median_or_zero(node_ms[static_cast<std::size_t>(k)]);
  if (o.json) {
    std::cout << j.dump() << std::endl;
  } else {
    std::printf("dam break, voxel %.3g m, %zu particles, %d threads, pressure tolerance %.0e\n", o.voxel, particles,
                j["threads"].get<int>(), scene.model->pressure_tolerance);
    std::printf("  ms per step            %.2f\n", median_or_zero(ms));
    std::printf("  us per particle-step   %.3f\n", median_or_zero(us));
    std::printf("  substeps               %.1f\n", median_or_zero(sub));
    std::printf("  pressure iterations    %.1f (median residual %.2e)\n", median_or_zero(it), median_or_zero(res));
    if (scene.model->viscosity > 0)
      std::printf("  viscosity iterations   %.1f (median residual %.2e, tolerance %.0e)\n", median_or_zero(vit),
                  median_or_zero(vres), kernels::ViscosityOptions{}.tolerance);
    std::printf("  active voxels          %.0f\n", median_or_zero(act));
    std::printf("  peak RSS               %.1f MiB\n", static_cast<double>(peak_rss_bytes()) / (1 << 20));
    std::printf("  state bytes/particle   %.0f\n", j["state_bytes_per_particle"].get<double>());
    std::printf("  state hash             %s (positions and velocities after %d steps)\n", hash_hex.c_str(), o.steps);
    for (int k = 0; k < engine::kNodeCount; ++k)
      std::printf("    %-20s %.2f ms\n", engine::node_name(static_cast<engine::Node>(k)),
                  median_or_zero(node_ms[static_cast<std::size_t>(k)]));
  }
  return kExitOk;
}

}  // namespace

void add_bench_command(Cli& cli) {
  struct Benchmark {
    CLI::App* app;
    std::function<int()> run;
  };
  auto benchmarks = std::make_shared<std::vector<Benchmark>>();
  CLI::App* group = cli.add("bench", "Benchmarks (see `decant bench --help`)", [benchmarks] {
    for (const Benchmark& b : *benchmarks)
      if (b.app->parsed()) return b.run();
    std::cerr << "decant bench: expected a benchmark name (dambreak, paper)\n";
    return kExitUsage;
  });
  auto add_benchmark = [&](const std::string& name, const std::string& what, std::function<int()> run) {
    CLI::App* app = group->add_subcommand(name, what);
    benchmarks->push_back({app, std::move(run)});
    return app;
  };

  auto dam = std::make_shared<DamBreakOptions>();
  CLI::App* d = add_benchmark("dambreak", "The reference dam break: medians of ms per step, us per particle-step, ...",
                              [dam] { return run_dambreak(*dam); });
  d->add_option("--voxel", dam->voxel, "Voxel size, m (0.04: ~105k particles, 0.02: ~840k)")
      ->check(CLI::Range(0.005, 0.5));
  d->add_option("--steps", dam->steps, "Steps of 1/60 s")->check(CLI::Range(1, 100000));
  d->add_option("--viscosity", dam->viscosity, "Dynamic viscosity, Pa s (0: inviscid, the viscous solve is skipped)")
      ->check(CLI::Range(0.0, 1e5));
  d->add_flag("--json", dam->json, "One JSON object on stdout");

  // `bench paper` (tools/cmd_bench_paper.cpp): the paper's four benchmarks, its Table 2.
  auto paper_run = std::make_shared<std::function<int()>>();
  CLI::App* p = add_benchmark("paper", "The paper's four benchmarks planned end to end: its Table 2 (CSV, JSON)",
                              [paper_run] { return (*paper_run)(); });
  *paper_run = configure_bench_paper(*p, cli.globals());
}

}  // namespace decant::cli
