// Planner benchmarks (issue 6): per-row kinematics, every energy and constraint family
// with its gradient, and the two-pass initialization Q_C1 + Q_C2 for N = 1501, D = 7
// (iiwa14: the hand-built problem of tests/io/iiwa_problem.h with an analytic field, and
// the bundled scene bench/scenes/iiwa_bottle_glass.json with its OpenVDB field). Run from
// a Release build:
//   build/bench/decant_planner_bench --benchmark_filter=Initialization
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <map>
#include <memory>
#include <mutex>
#include <random>

#include "planner/energies/constraints.h"
#include "planner/energies/guidance.h"
#include "planner/energies/trust_region.h"
#include "planner/energies/obstacle.h"
#include "planner/energies/pouring.h"
#include "planner/energies/smooth.h"
#include "engine/fluid_state.h"
#include "engine/simulator.h"
#include "io/scene.h"
#include "io/scene_to_liquid.h"
#include "io/scene_to_problem.h"
#include "io/trajectory_io.h"
#include "kernels/process_time.h"
#include "planner/initialization.h"
#include "planner/planning_loop.h"
#include "tests/io/iiwa_problem.h"

namespace {

using namespace decant;

const planner::PouringProblem& problem() {
  static const planner::PouringProblem p = testing::iiwa_bottle_glass_problem();
  return p;
}

// The same problem with N rows over its 15 s (Δt = 15 / (N - 1)): the size sweep of the
// per-row kinematics, energies and constraints (N = 1501 is the paper's Δt = 0.01 s).
const planner::PouringProblem& problem_with_rows(int rows) {
  static std::map<int, std::unique_ptr<planner::PouringProblem>> cache;  // benchmarks run one at a time
  auto& p = cache[rows];
  if (!p) {
    p = std::make_unique<planner::PouringProblem>(problem());
    p->dt = p->duration / (rows - 1);
  }
  return *p;
}
void rows_sweep(benchmark::internal::Benchmark* b) {
  for (int rows : {376, 751, 1501, 3001}) b->Arg(rows);
}
void per_row(benchmark::State& state, const planner::PouringProblem& p) {
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()) * p.steps());
  state.counters["rows"] = p.steps();
}

const planner::PouringProblem& bundled_problem() {
  static const planner::PouringProblem p = io::load_pouring_problem(
      std::string(DECANT_TEST_DATA_DIR) + "/../../bench/scenes/iiwa_bottle_glass.json");
  return p;
}

Eigen::MatrixXd sample_trajectory(const planner::PouringProblem& p) {
  std::mt19937 rng(1);
  std::normal_distribution<double> n(0.0, 0.002);
  Eigen::MatrixXd q = p.q1.transpose().replicate(p.steps(), 1);
  for (int i = 1; i < q.rows(); ++i)
    for (int j = 0; j < q.cols(); ++j) q(i, j) = q(i - 1, j) + n(rng);
  return q;
}

void BM_Kinematics(benchmark::State& state) {
  const auto& p = problem_with_rows(static_cast<int>(state.range(0)));
  planner::TrajectoryKinematics kin(p);
  Eigen::MatrixXd q = sample_trajectory(p);
  for (auto _ : state) {
    q(1, 0) += 1e-12;  // defeat the unchanged-trajectory shortcut
    kin.compute(q);
    benchmark::ClobberMemory();
  }
  per_row(state, p);
  state.counters["spheres"] = kin.spheres();
}
BENCHMARK(BM_Kinematics)->Apply(rows_sweep)->Unit(benchmark::kMillisecond);

template <class MakeEnergy>
void energy_bench(benchmark::State& state, MakeEnergy make) {
  const auto& p = problem_with_rows(static_cast<int>(state.range(0)));
  planner::TrajectoryKinematics kin(p);
  kin.compute(sample_trajectory(p));
  std::unique_ptr<planner::Energy> e = make();
  Eigen::MatrixXd g = Eigen::MatrixXd::Zero(p.steps(), p.dofs());
  for (auto _ : state) {
    g.setZero();
    benchmark::DoNotOptimize(e->evaluate(kin, &g));
  }
  per_row(state, p);
}
void BM_EnergyObstacleStatic(benchmark::State& s) {
  energy_bench(s, [] { return std::make_unique<planner::ObstacleEnergy>(planner::ObstacleEnergy::Part::Static); });
}
void BM_EnergyObstacleSelf(benchmark::State& s) {
  energy_bench(s, [] { return std::make_unique<planner::ObstacleEnergy>(planner::ObstacleEnergy::Part::Self); });
}
void BM_EnergySmooth(benchmark::State& s) {
  energy_bench(s, [] { return std::make_unique<planner::SmoothEnergy>(); });
}
void BM_EnergyDir(benchmark::State& s) {
  energy_bench(s, [] { return std::make_unique<planner::DirectionEnergy>(); });
}
BENCHMARK(BM_EnergyObstacleStatic)->Apply(rows_sweep)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_EnergyObstacleSelf)->Apply(rows_sweep)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_EnergySmooth)->Apply(rows_sweep)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_EnergyDir)->Apply(rows_sweep)->Unit(benchmark::kMicrosecond);

template <class Family>
void BM_Constraint(benchmark::State& state) {
  const auto& p = problem_with_rows(static_cast<int>(state.range(0)));
  planner::TrajectoryKinematics kin(p);
  kin.compute(sample_trajectory(p));
  Family fam;
  const int blocks = p.solver.constraint_blocks;
  std::vector<double> c(blocks);
  std::vector<Eigen::MatrixXd> g(blocks, Eigen::MatrixXd::Zero(p.steps(), p.dofs()));
  for (auto _ : state) {
    fam.aggregate(kin, blocks, c.data(), &g);
    benchmark::DoNotOptimize(c.data());
  }
  per_row(state, p);
}
BENCHMARK(BM_Constraint<planner::PositionLimits>)->Apply(rows_sweep)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Constraint<planner::ObstacleClearance>)->Apply(rows_sweep)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Constraint<planner::SelfClearance>)->Apply(rows_sweep)->Unit(benchmark::kMicrosecond);

// Q_C1 + Q_C2 (Algorithm 1, lines 1–2): the target is ≤ 2 s on 2 cores.
void initialization_counters(benchmark::State& state, const planner::PouringProblem& p) {
  for (auto _ : state) {
    const planner::InitializationResult r = planner::initialize(p);
    const int evals = r.pass1.evaluations + r.pass2.evaluations;
    state.counters["feasible"] = r.feasible;
    state.counters["evaluations"] = evals;
    state.counters["pass1_evals"] = r.pass1.evaluations;
    state.counters["pass2_evals"] = r.pass2.evaluations;
    state.counters["pass1_s"] = r.pass1.seconds;
    state.counters["pass2_s"] = r.pass2.seconds;
    state.counters["total_s"] = r.seconds;
    state.counters["ms_per_evaluation"] = 1e3 * (r.pass1.seconds + r.pass2.seconds) / evals;
    state.counters["reach_mm"] = 1e3 * r.pass1_end.hint_distance;
    state.counters["height_mm"] = 1e3 * r.pass1_end.height;
    state.counters["tilt_deg"] = r.pass2_end.axis_tilt_deg;
  }
}
void BM_Initialization(benchmark::State& state) {
  planner::PouringProblem p = problem();
  p.solver.parameterization =
      state.range(0) == 0 ? planner::Parameterization::Increments : planner::Parameterization::Positions;
  initialization_counters(state, p);
}
BENCHMARK(BM_Initialization)->Arg(0)->Arg(1)->Unit(benchmark::kSecond)->Iterations(1)
    ->MeasureProcessCPUTime()->UseRealTime();

// The bundled scene: OpenVDB distance field, fitted container spheres. Arg 0: c_hint's
// target above the glass (planner/hint_target.h); Arg 1: at c_Os0 itself (the paper's
// literal target, unreachable under the hard clearances: the earlier behaviour); Arg 2: as
// 0 with the joint positions as variables (optimizer.h). CPU time is the process's (all
// threads): on an idle 2-core machine the wall time is about CPU / 2.
void BM_InitializationBundled(benchmark::State& state) {
  planner::PouringProblem p = bundled_problem();
  if (state.range(0) == 1) p.hint_height = 0.0;
  if (state.range(0) == 2) p.solver.parameterization = planner::Parameterization::Positions;
  state.counters["hint_height_mm"] = 1e3 * p.hint_height;
  initialization_counters(state, p);
}
BENCHMARK(BM_InitializationBundled)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kSecond)->Iterations(1)
    ->MeasureProcessCPUTime()->UseRealTime();

// Solver tolerances on the bundled scene: Args = {-log10 ftol_rel, -log10 inner_ftol_rel,
// inner_max_evaluations, lbfgs_memory} (SolverOptions in planner/problem.h).
void BM_InitializationBundledTolerances(benchmark::State& state) {
  planner::PouringProblem p = bundled_problem();
  p.solver.ftol_rel = std::pow(10.0, -static_cast<double>(state.range(0)));
  p.solver.xtol_rel = p.solver.ftol_rel;
  p.solver.inner_ftol_rel = std::pow(10.0, -static_cast<double>(state.range(1)));
  p.solver.inner_max_evaluations = static_cast<int>(state.range(2));
  p.solver.lbfgs_memory = static_cast<int>(state.range(3));
  initialization_counters(state, p);
}
BENCHMARK(BM_InitializationBundledTolerances)
    ->Args({4, 6, 100, 20})->Args({3, 6, 100, 20})->Args({4, 5, 100, 20})->Args({3, 5, 100, 20})
    ->Args({3, 5, 50, 20})->Args({4, 6, 100, 10})
    ->Unit(benchmark::kSecond)->Iterations(1)->MeasureProcessCPUTime()->UseRealTime();

// One objective evaluation with gradient (kinematics + every initialization energy) and
// the three constraint families on the bundled scene at a perturbed trajectory.
void BM_EvaluationBundled(benchmark::State& state) {
  const auto& p = bundled_problem();
  planner::TrajectoryOptimizer opt(p);
  planner::add_initialization_energies(opt, p, p.hint_weight_pass1);
  Eigen::MatrixXd q = sample_trajectory(p);
  Eigen::MatrixXd g;
  for (auto _ : state) {
    q(1, 0) += 1e-12;
    benchmark::DoNotOptimize(opt.evaluate(q, &g));
  }
  state.counters["field_queries"] = static_cast<double>(opt.kinematics().field_queries());
  state.counters["spheres_x_rows"] = static_cast<double>(opt.kinematics().spheres()) * p.steps();
}
BENCHMARK(BM_EvaluationBundled)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();

// --- The refinement (Algorithm 1, k >= 3) at the paper's size, without simulating ------
// Q_C2 of the bundled scene, and L synthetic c_guide* terms shaped like a real pass's
// (issue 8: ~54,000 valid streamlines at 60k particles): particle j leaves the opening
// at a phase-2 row that varies with j, 5 mm around the opening centre, at 0.2-0.5 m/s,
// and falls freely for M points (the analyser's S2 segments: K = 21 and grown); the
// curve is stored in the container frame at that row, as the analyser hands it over.
const planner::Trajectory& bundled_q_c2() {
  static const planner::Trajectory q = planner::initialize(bundled_problem()).q_c2;
  return q;
}

void add_synthetic_terms(planner::GuidanceEnergy& guide, const planner::PouringProblem& p,
                         const planner::Trajectory& q, std::size_t terms, int points) {
  const std::vector<kernels::Pose> poses = planner::container_poses(p, q);
  planner::TrajectoryKinematics kin(p);
  kin.compute(q.q);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const int first = p.phase_steps() - 100, rows = p.steps() - points - first;
  const Eigen::Vector3d g(0, 0, -9.81);
  for (std::size_t j = 0; j < terms; ++j) {
    const int row = first + static_cast<int>(j % static_cast<std::size_t>(rows));
    const Eigen::Vector3d x0 = kin.opening(row) + 0.005 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    Eigen::Vector3d v = p.target_opening - kin.opening(row);
    v.z() = 0;
    v = (0.35 + 0.15 * u(rng)) * v.normalized() + Eigen::Vector3d(0.05 * u(rng), 0.05 * u(rng), 0);
    const Eigen::Isometry3d inv = poses[static_cast<std::size_t>(row)].isometry().inverse();
    std::vector<Eigen::Vector3d> curve(static_cast<std::size_t>(points));
    for (int m = 0; m < points; ++m) {
      const double t = m * p.dt;
      curve[static_cast<std::size_t>(m)] = inv * (x0 + v * t + 0.5 * g * t * t);
    }
    guide.add_term(j, row, curve);
  }
}

// c_guide* alone, value + gradient: Args = {terms, points per curve}.
void BM_GuidanceEnergy(benchmark::State& state) {
  const auto& p = bundled_problem();
  const planner::Trajectory& q = bundled_q_c2();
  planner::GuidanceEnergy guide(1.0, planner::GuidanceEnergy::Scale::Sum);
  add_synthetic_terms(guide, p, q, static_cast<std::size_t>(state.range(0)), static_cast<int>(state.range(1)));
  planner::TrajectoryKinematics kin(p);
  kin.compute(q.q);
  Eigen::MatrixXd g = Eigen::MatrixXd::Zero(p.steps(), p.dofs());
  guide.evaluate(kin, &g);  // the first evaluation after add_term indexes the terms by row
  for (auto _ : state) {
    g.setZero();
    benchmark::DoNotOptimize(guide.evaluate(kin, &g));
  }
  state.counters["terms"] = static_cast<double>(guide.terms());
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_GuidanceEnergy)->Args({6000, 40})->Args({54000, 20})->Args({54000, 40})->Args({54000, 80})
    ->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();

// One refinement objective evaluation with gradient: kinematics + every term of (1) with
// (3) (as the planning loop builds it) + c_trust, L = range(0) terms of 40 points.
// mean = false: the paper's sum with weight 1 (what main had before the mean: the same
// objective as before, for before/after ratios); true: the loop's default, 1000 × the mean.
void refinement_optimizer(planner::TrajectoryOptimizer& opt, const planner::PouringProblem& p,
                          const planner::Trajectory& q, std::size_t terms, bool mean = false) {
  planner::add_initialization_energies(opt, p, 0.0);
  planner::add_phase2_energies(opt, p);
  auto guide = mean ? std::make_unique<planner::GuidanceEnergy>(planner::LoopOptions{}.guide_weight)
                    : std::make_unique<planner::GuidanceEnergy>(1.0, planner::GuidanceEnergy::Scale::Sum);
  add_synthetic_terms(*guide, p, q, terms, 40);
  opt.add_energy(std::move(guide));
  // The bundled scenes' trust weight, 100 per row (a mean over N rows: 100·N).
  opt.add_energy(std::make_unique<planner::TrustRegionEnergy>(q.q, 100.0 * static_cast<double>(q.q.rows())));
}
void BM_RefinementEvaluation(benchmark::State& state) {
  const auto& p = bundled_problem();
  const planner::Trajectory& q = bundled_q_c2();
  planner::TrajectoryOptimizer opt(p);
  refinement_optimizer(opt, p, q, static_cast<std::size_t>(state.range(0)));
  Eigen::MatrixXd qq = q.q, g;
  opt.evaluate(qq, &g);  // indexes c_guide*'s terms (once per refinement)
  for (auto _ : state) {
    qq(1, 0) += 1e-12;
    benchmark::DoNotOptimize(opt.evaluate(qq, &g));
  }
}
BENCHMARK(BM_RefinementEvaluation)->Arg(0)->Arg(54000)->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()->UseRealTime();

// A whole refinement optimization Q_Ck>2 from Q_C2 (Table 2's "each Q_Ck>2 < 3 s"), with
// L = range(0) synthetic terms and the scene's trust weight (100·N); range(1) = 1: c_guide*
// as the loop builds it (mean, guide_weight 1000), 0: the paper's sum.
void BM_RefinementSolve(benchmark::State& state) {
  const auto& p = bundled_problem();
  const planner::Trajectory& q = bundled_q_c2();
  for (auto _ : state) {
    planner::TrajectoryOptimizer opt(p);
    refinement_optimizer(opt, p, q, static_cast<std::size_t>(state.range(0)), state.range(1) == 1);
    const planner::SolveOutcome out = opt.solve(q, "refinement");
    state.counters["feasible"] = out.record.feasible;
    state.counters["evaluations"] = out.record.evaluations;
    state.counters["solve_s"] = out.record.seconds;
    state.counters["ms_per_evaluation"] = 1e3 * out.record.seconds_per_evaluation;
    state.counters["delta_q"] = planner::trajectory_distance(q, out.trajectory);
    for (const auto& t : out.record.terms)
      if (t.name == "guide") state.counters["guide"] = t.value;
    if (!out.record.iterations.empty())
      for (const auto& t : out.record.iterations.front().terms)
        if (t.name == "guide") state.counters["guide_start"] = t.value;
    state.counters["objective_start"] = out.record.iterations.empty() ? 0.0 : out.record.iterations.front().objective;
    state.counters["objective"] = out.record.objective;
    state.counters["status_maxeval"] = out.record.status.find("eval") != std::string::npos;
  }
}
BENCHMARK(BM_RefinementSolve)->Args({6000, 0})->Args({54000, 0})->Args({54000, 1})->Unit(benchmark::kSecond)->Iterations(1)
    ->MeasureProcessCPUTime()->UseRealTime();

}  // namespace

// What the planning loop's pass costs above the engine alone (issue 8: one 1500-step pass
// <= 1 min "including what the loop adds"), at the paper's size: the paper bottle, mu 0.5
// (bench/scenes/paper_bottle_mu0.5.json, 59,214 particles; DECANT_PAPER_SCENE overrides),
// along its Q_C2 (DECANT_PAPER_TRAJECTORY: a CSV, else the initialization runs once), the
// first range(1) steps. range(0) = 0: the simulator alone, as simulate_pass sets it up;
// 1: planner::simulate_pass with a GuidanceEnergy, as the loop runs it (streamline analysis
// and c_guide* terms on the frame sink's node, beside the next steps). Counters: CPU ms
// per step (process CPU of the pass / steps: the figure that holds on a loaded machine),
// the median step's wall ms (StepStats::seconds: the graph alone), and "outside_steps_ms"
// = (pass wall − Σ step wall) / steps: time the pass spent not stepping, i.e. waiting for
// a sink that fell max_frame_lag frames behind, the final flush and the loop's own work;
// the loop minus the engine's is the delay the analysis puts on the steps. Alternate the
// two with --benchmark_repetitions=3 --benchmark_enable_random_interleaving=true.
struct PaperPassSetup {
  io::Scene scene;
  planner::PouringProblem problem;
  planner::LiquidSetup liquid;
  planner::LoopOptions options;
  planner::Trajectory q;
};
const PaperPassSetup& paper_pass_setup() {
  static const PaperPassSetup s = [] {
    PaperPassSetup r;
    const char* scene = std::getenv("DECANT_PAPER_SCENE");
    r.scene = io::load_scene(scene ? std::string(scene)
                                   : std::string(DECANT_TEST_DATA_DIR) + "/../../bench/scenes/paper_bottle_mu0.5.json");
    r.problem = io::scene_to_problem(r.scene);
    r.liquid = io::scene_to_liquid(r.scene);
    r.options = io::loop_options_from_scene(r.scene);
    if (const char* csv = std::getenv("DECANT_PAPER_TRAJECTORY")) {
      r.q = io::read_trajectory_csv(csv);
    } else {
      const planner::InitializationResult init = planner::initialize(r.problem);
      r.q = init.q_c2;
    }
    return r;
  }();
  return s;
}
void BM_PaperPass(benchmark::State& state) {
  const PaperPassSetup& s = paper_pass_setup();
  const bool loop = state.range(0) == 1;
  planner::Trajectory q = s.q;
  const int steps = std::min(static_cast<int>(state.range(1)), q.steps() - 1);
  q.q.conservativeResize(steps + 1, Eigen::NoChange);
  double cpu = 0, wall = 0, analyse = 0;
  std::vector<double> step_s;
  std::size_t terms = 0;
  for (auto _ : state) {
    step_s.clear();
    const double c0 = kernels::process_cpu_seconds();
    const auto t0 = std::chrono::steady_clock::now();
    if (loop) {
      planner::LoopOptions o = s.options;
      std::mutex m;
      o.on_frame = [&](int, const engine::Frame& f) {
        std::lock_guard lock(m);
        step_s.push_back(f.stats.seconds);
      };
      planner::GuidanceEnergy guide(o.guide_weight);
      const planner::PassResult r = planner::simulate_pass(s.problem, s.liquid, q, o, &guide, "paper pass");
      analyse = r.analyse_seconds;
      terms = guide.terms();
    } else {
      const std::vector<kernels::Pose> poses = planner::container_poses(s.problem, q);
      auto model = std::make_shared<engine::FluidModel>(*s.liquid.model);
      model->solids[s.liquid.source_solid].poses = poses;
      std::vector<kernels::Vec3f> start(s.liquid.particles.size());
      for (std::size_t j = 0; j < start.size(); ++j) {
        const auto& p = s.liquid.particles[j];
        const Eigen::Vector3d w = poses[0].to_world(Eigen::Vector3d(p.x, p.y, p.z));
        start[j] = {static_cast<float>(w.x()), static_cast<float>(w.y()), static_cast<float>(w.z())};
      }
      engine::Simulator sim(model, engine::make_state(*model, start));
      for (int i = 0; i < steps; ++i) step_s.push_back(sim.step().seconds);
      sim.flush();
    }
    wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    cpu = kernels::process_cpu_seconds() - c0;
  }
  double sum = 0;
  for (double v : step_s) sum += v;
  std::vector<double> sorted = step_s;
  std::sort(sorted.begin(), sorted.end());
  state.counters["particles"] = static_cast<double>(s.liquid.particles.size());
  state.counters["steps"] = steps;
  state.counters["cpu_ms_per_step"] = 1e3 * cpu / steps;
  state.counters["wall_ms_per_step"] = 1e3 * wall / steps;
  state.counters["step_wall_ms_median"] = sorted.empty() ? 0.0 : 1e3 * sorted[sorted.size() / 2];
  state.counters["outside_steps_ms"] = 1e3 * (wall - sum) / steps;
  state.counters["analyse_ms_per_step"] = 1e3 * analyse / steps;
  state.counters["busy_cores"] = wall > 0 ? cpu / wall : 0.0;
  state.counters["guide_terms"] = static_cast<double>(terms);
}
BENCHMARK(BM_PaperPass)->Args({0, 200})->Args({1, 200})->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

BENCHMARK_MAIN();
