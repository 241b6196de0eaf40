// `decant bench paper`: the paper's four benchmarks (bench/scenes/paper_*.json: {long
// bottle, cup with handle} x mu in {0.01, 0.5} Pa s, Table 1) planned end to end with the
// planning loop of `decant plan` (planner::plan with tools/plan_run.h's options), and the
// paper's Table 2 for each: one simulation step, one pass, Q_C1 and Q_C2 (initialization),
// each Q_Ck>2 (optimization only), plus iterations to converge, where the liquid is after
// simulating Q_C2 and the final trajectory, busy cores and peak memory.
//
// Every benchmark runs in its own child process (this executable, `bench paper --one`), so
// that its peak RSS is its own; the parent prints the table and writes DIR/paper_table.csv
// and DIR/paper_table.json (and, from each child, DIR/NAME/plan.json: the loop's record).
//
// --spacing-scale S runs the same scenes with the particle spacing times S (S^3 times fewer
// particles; the liquid voxel is 2 x the spacing, so the grid coarsens alike) and
// --max-iterations caps the refinement: at the paper's 60k particles a plan does not yet
// run in reasonable time here, a coarser one does.
#include <sys/resource.h>
#include <sys/wait.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>
#include <sstream>
#include <string>
#include <vector>

#include "io/atomic_file.h"
#include "io/plan_record_io.h"
#include "io/scene.h"
#include "io/scene_to_liquid.h"
#include "io/scene_to_problem.h"
#include "kernels/error.h"
#include "planner/planning_loop.h"
#include "tools/cli.h"
#include "tools/interrupt.h"
#include "tools/measure.h"
#include "tools/plan_run.h"
#include "tools/progress.h"

#ifndef DECANT_BENCH_SCENES
#define DECANT_BENCH_SCENES "bench/scenes"
#endif

namespace decant::cli {
namespace fs = std::filesystem;
namespace {

// The four benchmarks, in the paper's order.
const std::array<const char*, 4> kPaperScenes = {"paper_bottle_mu0.01", "paper_bottle_mu0.5", "paper_cup_mu0.01",
                                                  "paper_cup_mu0.5"};

struct PaperOptions {
  std::vector<std::string> scenes;  // names (bottle_mu0.01, paper_bottle_mu0.01) or files; empty: all four
  std::string scenes_dir = DECANT_BENCH_SCENES;
  double spacing_scale = 1.0;       // particle spacing x this
  long particles = 0;               // > 0: this particle count instead (spacing from the fill)
  int max_iterations = -1;          // refinement iterations; < 0: the scene's
  std::string out = "bench_paper.out";
  bool json = false;
  bool one = false;                 // internal: run one scene here, print its JSON row
};

int active_threads() {
  return static_cast<int>(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
}

// A name or a file -> the scene file.
fs::path resolve_scene(const std::string& s, const fs::path& dir) {
  if (s.find('/') != std::string::npos || (s.size() > 5 && s.ends_with(".json"))) return s;
  for (const std::string& name : {s, "paper_" + s})
    if (fs::exists(dir / (name + ".json"))) return dir / (name + ".json");
  std::string known;
  for (const char* n : kPaperScenes) known += std::string(known.empty() ? "" : ", ") + n;
  fail("bench paper: --scene ", s, ": no ", (dir / (s + ".json")).string(), " nor ",
       (dir / ("paper_" + s + ".json")).string(), "; expected one of ", known, " (or a scene file)");
}

// The scene with its particle count or spacing changed as the options say (the scene's
// containers are analysed once, in load_scene; only the liquid is seeded anew).
io::Scene load_scaled_scene(const fs::path& file, double spacing_scale, long particles) {
  io::Scene scene = io::load_scene(file);
  io::LiquidSpec& l = scene.liquid;
  if (particles > 0) {
    l.particle_spacing = 0;
    l.particle_count = particles;
  } else if (l.particle_spacing > 0) {
    l.particle_spacing *= spacing_scale;
  } else {
    // spacing = (fill volume / count)^(1/3) (io/scene_to_liquid.h): S x the spacing is S^-3 x the count.
    l.particle_count = std::max(1L, std::lround(static_cast<double>(l.particle_count) /
                                                (spacing_scale * spacing_scale * spacing_scale)));
  }
  return scene;
}

nlohmann::json fractions(const planner::Outcome& o) {
  return {{"target", o.in_target}, {"source", o.in_source}, {"spilled", o.spilled}};
}

// One benchmark, planned here: its Table 2 row as JSON.
nlohmann::json run_one(const fs::path& file, const PaperOptions& o, bool quiet) {
  const io::Scene scene = load_scaled_scene(file, o.spacing_scale, o.particles);
  const planner::PouringProblem problem = io::scene_to_problem(scene);
  const planner::LiquidSetup liquid = io::scene_to_liquid(scene);
  planner::LoopOptions lo = loop_options_from_scene(scene);
  if (o.max_iterations >= 0) lo.max_iterations = o.max_iterations;
  lo.cancel = &install_interrupt_flag();
  Progress progress(!quiet);
  std::string phase;
  lo.progress = [&](const planner::PassProgress& p) {
    if (p.label != phase) {
      phase = p.label;
      progress.begin(scene.name + ": " + p.label, std::max(1L, p.total));
    }
    progress.update(p.done);
  };
  const double spacing = liquid.model->voxel_size / 2;  // io/scene_to_liquid.h: h = 2 x spacing
  spdlog::info("bench paper: {} — {} particles, spacing {:.2f} mm, voxel {:.2f} mm, N = {}, mu = {} Pa s, at most {} "
               "refinement iterations",
               scene.name, liquid.particles.size(), 1e3 * spacing, 1e3 * liquid.model->voxel_size, problem.steps(),
               liquid.model->viscosity, lo.max_iterations);

  const double load0 = load_average();
  const double cpu0 = process_cpu_seconds();
  const auto t0 = std::chrono::steady_clock::now();
  planner::PlanResult r;
  try {
    r = planner::plan(problem, liquid, lo, [&](const planner::LoopIteration&) {
      progress.end();
      phase.clear();
    });
  } catch (const Cancelled&) {
    progress.end();
    throw;
  }
  progress.end();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu = process_cpu_seconds() - cpu0;

  std::vector<double> pass_s, pass_cpu_s, step_ms, refine_s, busy;
  int steps = 0;
  double sim_s = 0, sim_cpu_s = 0;
  const planner::LoopIteration* q_c2 = nullptr;
  nlohmann::json iterations = nlohmann::json::array();
  double q_c1_s = std::nan(""), q_c2_s = std::nan("");
  for (const planner::LoopIteration& it : r.iterations) {
    if (it.k == 1) q_c1_s = it.optimize_seconds;
    if (it.k == 2) q_c2_s = it.optimize_seconds, q_c2 = &it;
    if (it.k >= 3) refine_s.push_back(it.optimize_seconds);
    nlohmann::json row = {{"k", it.k},
                          {"optimize_seconds", it.optimize_seconds},
                          {"wall_seconds", it.wall_seconds},
                          {"busy_cores", it.busy_cores},
                          {"delta_q", it.delta_q},
                          {"feasible", it.solve.feasible}};
    if (it.k >= 3) {  // the acceptance rule (planner/acceptance.h)
      row["start_k"] = it.start_k;
      row["trust_weight"] = it.trust_weight;
      row["accept_bar"] = it.accept_bar;
      row["accepted"] = it.accepted;
      row["outcome_change"] = it.outcome_change;
    }
    if (it.simulated) {
      pass_s.push_back(it.pass.simulate_seconds);
      pass_cpu_s.push_back(it.pass.cpu_seconds);
      if (it.pass.steps > 0) step_ms.push_back(1e3 * it.pass.simulate_seconds / it.pass.steps);
      steps += it.pass.steps;
      sim_s += it.pass.simulate_seconds;
      sim_cpu_s += it.pass.cpu_seconds;
      busy.push_back(it.busy_cores);
      row["pass_seconds"] = it.pass.simulate_seconds;
      row["pass_cpu_seconds"] = it.pass.cpu_seconds;
      row["analyse_seconds"] = it.pass.analyse_seconds;
      row["pass_steps"] = it.pass.steps;
      row["valid_streamlines"] = it.pass.valid_streamlines;
      row["outcome"] = fractions(it.pass.outcome);
    }
    iterations.push_back(row);
  }
  const double refine_max = refine_s.empty() ? std::nan("") : *std::max_element(refine_s.begin(), refine_s.end());
  auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); };

  nlohmann::json j;
  j["name"] = scene.name;
  j["scene"] = fs::absolute(file).string();
  j["particles"] = liquid.particles.size();
  j["particle_spacing_m"] = spacing;
  j["voxel_m"] = liquid.model->voxel_size;
  j["viscosity"] = liquid.model->viscosity;
  j["rows"] = problem.steps();
  j["dt"] = scene.time.dt;
  j["spacing_scale"] = o.spacing_scale;
  j["max_iterations"] = lo.max_iterations;
  j["threads"] = active_threads();
  j["load_average"] = load0;
  // Table 2.
  j["step_ms"] = steps > 0 ? nlohmann::json(1e3 * sim_s / steps) : nlohmann::json();  // mean over every pass
  j["step_cpu_ms"] = steps > 0 ? nlohmann::json(1e3 * sim_cpu_s / steps) : nlohmann::json();  // process CPU, every pass
  j["step_ms_median_pass"] = num(median(step_ms));
  j["pass_seconds"] = num(median(pass_s));                                           // median over passes
  j["pass_cpu_seconds"] = num(median(pass_cpu_s));                                  // median over passes
  j["passes"] = pass_s.size();
  j["q_c1_seconds"] = num(q_c1_s);
  j["q_c2_seconds"] = num(q_c2_s);
  j["q_ck_seconds_median"] = num(median(refine_s));
  j["q_ck_seconds_max"] = num(refine_max);
  j["q_ck_seconds"] = refine_s;
  // Per benchmark.
  j["feasible"] = r.feasible;
  j["infeasible"] = r.infeasible;
  j["converged"] = r.converged;
  j["stop_reason"] = planner::stop_reason_name(r.stop_reason);
  j["iterations"] = r.iterations.size();  // including the two initialization iterations
  j["refinements"] = r.iterations.size() > 2 ? r.iterations.size() - 2 : 0;
  int accepted = 0;
  for (const auto& it : r.iterations) accepted += it.k >= 3 && it.accepted;
  j["accepted_refinements"] = accepted;
  j["trust_weight"] = lo.trust_weight;
  j["accept_tolerance"] = lo.accept_tolerance;
  j["stop_epsilon"] = lo.stop_delta;
  j["stop_outcome"] = lo.stop_outcome;
  j["final_k"] = r.final_k;
  j["q_c2_outcome"] = q_c2 && q_c2->simulated ? fractions(q_c2->pass.outcome) : nlohmann::json();
  j["final_outcome"] = fractions(r.final_outcome);
  j["plan_seconds"] = wall;
  j["cpu_seconds"] = cpu;
  j["busy_cores"] = wall > 0 ? cpu / wall : 0.0;
  j["load_average_end"] = load_average();
  j["peak_rss_bytes"] = peak_rss_bytes();
  j["per_iteration"] = iterations;

  const fs::path dir = fs::path(o.out) / scene.name;
  io::ensure_directory(dir);
  nlohmann::json record = io::plan_to_json(r);
  record["scene"] = j["scene"];
  record["options"] = {{"max_iterations", lo.max_iterations}, {"spacing_scale", o.spacing_scale},
                       {"particles", liquid.particles.size()}, {"trust_weight", lo.trust_weight},
                       {"accept_tolerance", lo.accept_tolerance}, {"stop_epsilon", lo.stop_delta},
                       {"stop_outcome", lo.stop_outcome}};
  io::write_text_atomically(dir / "plan.json", record.dump(1) + "\n");
  j["plan_record"] = fs::absolute(dir / "plan.json").string();
  return j;
}

// Runs one benchmark in a child process; its JSON row.
nlohmann::json run_child(const fs::path& scene, const PaperOptions& o, const Globals& g) {
  const fs::path exe = fs::read_symlink("/proc/self/exe");
  std::ostringstream cmd;
  cmd.precision(17);
  cmd << '"' << exe.string() << "\" --log-level " << (g.quiet ? "error" : g.log_level);
  if (g.quiet) cmd << " --quiet";
  cmd << " --threads " << active_threads() << " bench paper --one --scene \"" << scene.string()
      << "\" --spacing-scale " << o.spacing_scale << " --particles " << o.particles << " --max-iterations "
      << o.max_iterations << " --out \"" << o.out << '"';
  spdlog::debug("bench paper: {}", cmd.str());
  FILE* pipe = popen(cmd.str().c_str(), "r");
  DECANT_CHECK(pipe != nullptr, "bench paper: could not start '", cmd.str(), "'");
  std::string out;
  std::array<char, 4096> buf{};
  while (std::size_t n = std::fread(buf.data(), 1, buf.size(), pipe)) out.append(buf.data(), n);
  const int status = pclose(pipe);
  if (WIFEXITED(status) && WEXITSTATUS(status) == 130) throw Cancelled("bench paper: interrupted");
  if (status != 0)
    fail("bench paper: ", scene.string(), " failed (exit status ", WIFEXITED(status) ? WEXITSTATUS(status) : status,
         "; its messages are above)");
  const auto brace = out.find('{');
  if (brace == std::string::npos) fail("bench paper: '", cmd.str(), "' printed no JSON: ", out);
  return nlohmann::json::parse(out.substr(brace));
}

std::string fmt_or_dash(const nlohmann::json& v, const char* f, double scale = 1.0) {
  if (!v.is_number()) return "-";
  char b[64];
  std::snprintf(b, sizeof b, f, scale * v.get<double>());
  return b;
}

std::string fractions_text(const nlohmann::json& f) {
  if (!f.is_object()) return "-";
  char b[64];
  std::snprintf(b, sizeof b, "%.1f/%.1f/%.1f", 100 * f["target"].get<double>(), 100 * f["source"].get<double>(),
                100 * f["spilled"].get<double>());
  return b;
}

void print_table(const std::vector<nlohmann::json>& rows, const PaperOptions& o) {
  std::printf("decant bench paper — Table 2 (paper: i7-4790, 8 threads, 60k particles: step 3.3 s, pass 0.9 h per "
              "1000 steps, Q_C1 and Q_C2 < 10 s, each Q_Ck>2 < 3 s)\n");
  std::printf("spacing scale %g%s, refinement iterations at most %s, %d threads\n\n", o.spacing_scale,
              o.particles > 0 ? (" (--particles " + std::to_string(o.particles) + ")").c_str() : "",
              o.max_iterations >= 0 ? std::to_string(o.max_iterations).c_str() : "the scene's", active_threads());
  std::printf("%-20s %9s %8s %11s %8s %7s %7s %13s %5s %4s %15s %15s %5s %8s %5s\n", "benchmark", "particles",
              "spacing", "step", "pass", "Q_C1", "Q_C2", "Q_Ck>2 med/max", "iters", "conv", "Q_C2 t/s/x%",
              "final t/s/x%", "busy", "peak", "load");
  std::printf("%-20s %9s %8s %11s %8s %7s %7s %13s %5s %4s %15s %15s %5s %8s %5s\n", "", "", "mm", "ms wall/cpu", "s", "s", "s",
              "s", "", "", "", "", "cores", "MiB", "");
  for (const nlohmann::json& r : rows) {
    const std::string refine = fmt_or_dash(r["q_ck_seconds_median"], "%.1f") + "/" +
                               fmt_or_dash(r["q_ck_seconds_max"], "%.1f");
    std::printf("%-20s %9ld %8.2f %11s %8s %7s %7s %13s %5d %4s %15s %15s %5.2f %8.0f %5.1f\n",
                r["name"].get<std::string>().c_str(), r["particles"].get<long>(),
                1e3 * r["particle_spacing_m"].get<double>(),
                (fmt_or_dash(r["step_ms"], "%.1f") + "/" + fmt_or_dash(r["step_cpu_ms"], "%.1f")).c_str(),
                fmt_or_dash(r["pass_seconds"], "%.1f").c_str(), fmt_or_dash(r["q_c1_seconds"], "%.1f").c_str(),
                fmt_or_dash(r["q_c2_seconds"], "%.1f").c_str(), refine.c_str(), r["iterations"].get<int>(),
                !r["converged"].get<bool>()                    ? "no"
                : r.value("stop_reason", std::string()) == "delta_q" ? "dQ"
                                                                     : "out",
                fractions_text(r["q_c2_outcome"]).c_str(),
                fractions_text(r["final_outcome"]).c_str(), r["busy_cores"].get<double>(),
                r["peak_rss_bytes"].get<double>() / (1 << 20), r["load_average"].get<double>());
  }
  std::printf("\nconv: dQ = stopped on the paper's ||Q_C(k-1) - Q_Ck|| < stop_epsilon, out = an accepted step moved "
              "the fraction in the target by less than stop_outcome, no = the iteration cap\n");
  std::printf("iters: all iterations including Q_C1 and Q_C2; t/s/x: %% of the liquid in the target / source / "
              "spilled; step: mean over every pass; pass: median\n");
}

void write_csv(const fs::path& path, const std::vector<nlohmann::json>& rows) {
  auto cell = [](const nlohmann::json& v) -> std::string {
    if (v.is_null()) return "";
    if (v.is_string()) return v.get<std::string>();
    if (v.is_boolean()) return v.get<bool>() ? "1" : "0";
    return v.dump();
  };
  io::write_file_atomically(path, [&](std::ostream& f) {
    f << "name,particles,particle_spacing_m,voxel_m,viscosity,rows,threads,load_average,step_ms,step_cpu_ms,pass_seconds,"
         "pass_cpu_seconds,passes,"
         "q_c1_seconds,q_c2_seconds,q_ck_seconds_median,q_ck_seconds_max,iterations,converged,stop_reason,feasible,final_k,"
         "q_c2_target,q_c2_source,q_c2_spilled,final_target,final_source,final_spilled,plan_seconds,cpu_seconds,"
         "busy_cores,peak_rss_bytes\n";
    for (const nlohmann::json& r : rows) {
      for (const char* k : {"name", "particles", "particle_spacing_m", "voxel_m", "viscosity", "rows", "threads",
                            "load_average", "step_ms", "step_cpu_ms", "pass_seconds", "pass_cpu_seconds", "passes",
                            "q_c1_seconds", "q_c2_seconds", "q_ck_seconds_median", "q_ck_seconds_max", "iterations", "converged", "stop_reason",
                            "feasible", "final_k"})
        f << cell(r[k]) << ',';
      for (const char* which : {"q_c2_outcome", "final_outcome"})
        for (const char* k : {"target", "source", "spilled"})
          f << (r[which].is_object() ? cell(r[which][k]) : std::string()) << ',';
      f << cell(r["plan_seconds"]) << ',' << cell(r["cpu_seconds"]) << ',' << cell(r["busy_cores"]) << ','
        << cell(r["peak_rss_bytes"]) << '\n';
    }
  });
}

int run_paper(const PaperOptions& o, const Globals& g) {
  std::vector<fs::path> files;
  if (o.scenes.empty())
    for (const char* n : kPaperScenes) files.push_back(resolve_scene(n, o.scenes_dir));
  for (const std::string& s : o.scenes) files.push_back(resolve_scene(s, o.scenes_dir));
  for (const fs::path& f : files)
    if (!fs::exists(f)) fail("bench paper: ", f.string(), " does not exist");
  if (o.one) {
    DECANT_CHECK(files.size() == 1, "bench paper --one: expected one --scene");
    try {
      std::cout << run_one(files.front(), o, g.quiet).dump() << std::endl;
    } catch (const Cancelled& e) {
      spdlog::warn("bench paper: {}", e.what());
      return 130;
    }
    return kExitOk;
  }
  io::ensure_directory(o.out);
  std::vector<nlohmann::json> rows;
  // Issue 8: all four planned end to end in <= 20 min: the whole run, child start-up and
  // scene loading included, wall and CPU (the children's, waited for).
  const auto t_all = std::chrono::steady_clock::now();
  const double cpu_all0 = children_cpu_seconds();
  const double load_all0 = load_average();
  try {
    for (const fs::path& f : files) {
      rows.push_back(run_child(f, o, g));
      spdlog::info("bench paper: {} planned in {:.1f} s", rows.back()["name"].get<std::string>(),
                   rows.back()["plan_seconds"].get<double>());
    }
  } catch (const Cancelled& e) {
    spdlog::warn("{}", e.what());
    return 130;
  }
  const double total_wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_all).count();
  const double total_cpu = children_cpu_seconds() - cpu_all0;
  double plans_wall = 0;
  for (const auto& r : rows) plans_wall += r["plan_seconds"].get<double>();
  const fs::path dir(o.out);
  nlohmann::json doc = {{"schema", "decant.bench_paper/1"},
                        {"total_seconds", total_wall},
                        {"total_cpu_seconds", total_cpu},
                        {"plans_seconds", plans_wall},
                        {"load_average_start", load_all0},
                        {"load_average_end", load_average()},
                        {"spacing_scale", o.spacing_scale},
                        {"particles", o.particles},
                        {"max_iterations", o.max_iterations},
                        {"threads", active_threads()},
                        {"benchmarks", rows},
                        {"csv", fs::absolute(dir / "paper_table.csv").string()},
                        {"json", fs::absolute(dir / "paper_table.json").string()}};
  write_csv(dir / "paper_table.csv", rows);
  io::write_text_atomically(dir / "paper_table.json", doc.dump(1) + "\n");
  if (o.json)
    std::cout << doc.dump(2) << std::endl;
  else {
    print_table(rows, o);
    std::printf("total: %.1f s wall (%.1f min; issue 8: <= 20 min for the four), %.1f s CPU, %.2f busy cores; plans "
                "alone %.1f s; load average %.1f at the start, %.1f at the end\n",
                total_wall, total_wall / 60, total_cpu, total_wall > 0 ? total_cpu / total_wall : 0.0, plans_wall,
                load_all0, load_average());
  }
  bool all_feasible = true;
  for (const auto& r : rows) all_feasible = all_feasible && r["feasible"].get<bool>();
  return all_feasible ? kExitOk : kExitFailure;
}

}  // namespace

// Declares `bench paper`'s options on `app` and returns what runs it (tools/cmd_bench.cpp).
std::function<int()> configure_bench_paper(CLI::App& app, const Globals& globals) {
  auto o = std::make_shared<PaperOptions>();
  app.add_option("--scene", o->scenes,
                 "A benchmark (bottle_mu0.01, bottle_mu0.5, cup_mu0.01, cup_mu0.5, with or without paper_) or a scene "
                 "file; repeatable (default: the four)");
  app.add_option("--scenes-dir", o->scenes_dir, "Where the paper_*.json scenes are")->check(CLI::ExistingDirectory);
  app.add_option("--spacing-scale", o->spacing_scale,
                 "Particle spacing x this (S^3 times fewer particles; the liquid voxel follows)")
      ->check(CLI::Range(0.25, 20.0));
  app.add_option("--particles", o->particles, "This particle count instead (the spacing follows from the fill)")
      ->check(CLI::Range(0L, 100000000L));
  app.add_option("--max-iterations", o->max_iterations, "Refinement iterations at most (default: the scene's)")
      ->check(CLI::Range(-1, 1000));
  app.add_option("--out", o->out, "Output folder: paper_table.csv, paper_table.json, NAME/plan.json");
  app.add_flag("--json", o->json, "Print the JSON document instead of the table");
  app.add_flag("--one", o->one, "Internal: plan one --scene in this process and print its JSON row")
      ->group("");  // hidden
  return [o, &globals] { return run_paper(*o, globals); };
}

}  // namespace decant::cli
