// `decant plan SCENE --init-only --out DIR`: Algorithm 1, lines 1–2 (the two-pass
// initialization) on a scene file. Writes DIR/trajectory.csv (time + one column per joint),
// DIR/trajectory.json and DIR/solve.json (every outer iteration of both passes), each
// atomically, and a JSON summary on stdout. Exit 0 only if Q_C2 is feasible; an infeasible
// result still writes solve.json (saying which constraint at which step) but no trajectory.
//
// Without --init-only the full loop runs (tools/plan_run.h); --resume DIR continues one.
// (Originally: the full loop replaces run_initialization() by the planning loop
// behind the same options; PlanOptions gathers what the command line sets.
#include <spdlog/spdlog.h>

#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>

#include "io/atomic_file.h"
#include "io/scene_to_problem.h"
#include "io/solve_record_io.h"
#include "io/trajectory_io.h"
#include "kernels/error.h"
#include "planner/initialization.h"
#include "tools/cli.h"
#include "tools/plan_run.h"

namespace decant::cli {

namespace {

struct PlanOptions {
  std::string scene;
  std::string out;
  bool init_only = false;
  std::string parameterization = "increments";
};

nlohmann::json summary_of(const planner::InitializationResult& r, const PlanOptions& o) {
  nlohmann::json passes = nlohmann::json::array();
  auto pass = [](const planner::SolveRecord& s, const planner::PhaseEndReport& e) {
    return nlohmann::json{{"pass", s.pass},
                          {"status", s.status},
                          {"feasible", s.feasible},
                          {"evaluations", s.evaluations},
                          {"seconds", s.seconds},
                          {"seconds_per_evaluation", s.seconds_per_evaluation},
                          {"outer_iterations", s.iterations.empty() ? 0 : s.iterations.back().outer},
                          {"opening_distance_m", e.opening_distance},
                          {"hint_distance_m", e.hint_distance},
                          {"height_m", e.height},
                          {"axis_tilt_deg", e.axis_tilt_deg}};
  };
  passes.push_back(pass(r.pass1, r.pass1_end));
  if (r.pass2_run) passes.push_back(pass(r.pass2, r.pass2_end));
  const std::filesystem::path dir(o.out);
  nlohmann::json files = {{"solve", (dir / "solve.json").string()}};
  if (r.feasible) {
    files["trajectory_csv"] = (dir / "trajectory.csv").string();
    files["trajectory_json"] = (dir / "trajectory.json").string();
  }
  return {{"scene", o.scene},
          {"mode", "init-only"},
          {"feasible", r.feasible},
          {"infeasible", r.infeasible},
          {"seconds", r.seconds},
          {"passes", passes},
          {"files", files}};
}

int run_initialization(const PlanOptions& o) {
  planner::PouringProblem problem = io::load_pouring_problem(o.scene);
  if (o.parameterization == "positions")
    problem.solver.parameterization = planner::Parameterization::Positions;
  spdlog::info("plan: {} — N = {}, D = {}, P = {}", o.scene, problem.steps(), problem.dofs(),
               problem.phase_steps());
  const planner::InitializationResult r = planner::initialize(problem);
  spdlog::info("plan: pass 1 {} in {:.3f} s ({} evaluations){}", r.pass1.status, r.pass1.seconds,
               r.pass1.evaluations, r.pass2_run ? "" : "; pass 2 not run");
  if (r.pass2_run)
    spdlog::info("plan: pass 2 {} in {:.3f} s ({} evaluations)", r.pass2.status, r.pass2.seconds,
                 r.pass2.evaluations);
  const std::filesystem::path dir(o.out);
  io::ensure_directory(dir);
  io::write_text_atomically(dir / "solve.json", io::initialization_to_json(r).dump(1) + "\n");
  if (r.feasible) {
    io::write_trajectory_csv(dir / "trajectory.csv", r.q_c2);
    io::write_trajectory_json(dir / "trajectory.json", r.q_c2);
  } else {
    spdlog::error("plan: {}", r.infeasible);
  }
  nlohmann::json summary = summary_of(r, o);
  summary["hint_height_m"] = problem.hint_height;  // c_hint's target above c_Os0
  std::cout << summary.dump(2) << std::endl;
  return r.feasible ? kExitOk : kExitFailure;
}

}  // namespace

void add_plan_command(Cli& cli) {
  auto o = std::make_shared<PlanOptions>();
  auto full = std::make_shared<FullPlanOptions>();
  auto resume = std::make_shared<std::string>();
  CLI::App* sub = cli.add(
      "plan",
      "Plan a pour for a scene: Algorithm 1 (initialization, then simulate -> analyse -> "
      "re-optimize); --init-only: the two-pass initialization; --resume DIR: continue a run",
      [o, full, resume, &cli] {
        if (!resume->empty()) {
          if (o->init_only) {
            std::cerr << "decant plan: --resume and --init-only exclude each other\n";
            return kExitUsage;
          }
          full->scene = o->scene;
          full->out = *resume;
          full->resume = true;
          full->quiet = cli.globals().quiet;
          return run_full_plan(*full);
        }
        if (o->scene.empty() || o->out.empty()) {
          std::cerr << "decant plan: SCENE and --out DIR are required (or --resume DIR)\n";
          return kExitUsage;
        }
        if (o->init_only) return run_initialization(*o);
        full->scene = o->scene;
        full->out = o->out;
        full->quiet = cli.globals().quiet;
        return run_full_plan(*full);
      });
  sub->add_option("scene", o->scene, "Scene JSON file")->check(CLI::ExistingFile);
  sub->add_option("--out", o->out, "Output directory");
  sub->add_flag("--init-only", o->init_only, "Only Q_C1 and Q_C2 (Algorithm 1, lines 1-2)");
  sub->add_option("--resume", *resume, "Continue the interrupted run in DIR after its last completed iteration")
      ->check(CLI::ExistingDirectory);
  sub->add_option("--max-iterations", full->max_iterations,
                  "Refinement iterations at most (default: the scene's /planner/max_iterations)")
      ->check(CLI::Range(0, 1000));
  sub->add_flag("!--no-frames", full->frames, "Do not write the VDB frames of each pass");
  sub->add_option("--memory-budget", full->memory_budget,
                  "Refuse a scene whose estimated memory exceeds this (8G, 500M, 40%; default: 50% of RAM)");
  sub->add_option("--parameterization", o->parameterization,
                  "Optimizer variables: increments (default) or positions")
      ->check(CLI::IsMember({"increments", "positions"}));
}

}  // namespace decant::cli
