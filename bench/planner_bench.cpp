// Planner benchmarks (issue 6): per-row kinematics, every energy and constraint family
// with its gradient, and the two-pass initialization Q_C1 + Q_C2 for N = 1501, D = 7
// (iiwa14: the hand-built problem of tests/io/iiwa_problem.h with an analytic field, and
// the bundled scene bench/scenes/iiwa_bottle_glass.json with its OpenVDB field). Run from
// a Release build:
//   build/bench/decant_planner_bench --benchmark_filter=Initialization
#include <benchmark/benchmark.h>

#include <cmath>
#include <memory>
#include <random>

#include "planner/energies/constraints.h"
#include "planner/energies/obstacle.h"
#include "planner/energies/pouring.h"
#include "planner/energies/smooth.h"
#include "io/scene_to_problem.h"
#include "planner/initialization.h"
#include "tests/io/iiwa_problem.h"

namespace {

using namespace decant;

const planner::PouringProblem& problem() {
  static const planner::PouringProblem p = testing::iiwa_bottle_glass_problem();
  return p;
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
  const auto& p = problem();
  planner::TrajectoryKinematics kin(p);
  Eigen::MatrixXd q = sample_trajectory(p);
  for (auto _ : state) {
    q(1, 0) += 1e-12;  // defeat the unchanged-trajectory shortcut
    kin.compute(q);
    benchmark::ClobberMemory();
  }
  state.counters["rows"] = p.steps();
  state.counters["spheres"] = kin.spheres();
}
BENCHMARK(BM_Kinematics)->Unit(benchmark::kMillisecond);

template <class MakeEnergy>
void energy_bench(benchmark::State& state, MakeEnergy make) {
  const auto& p = problem();
  planner::TrajectoryKinematics kin(p);
  kin.compute(sample_trajectory(p));
  std::unique_ptr<planner::Energy> e = make();
  Eigen::MatrixXd g = Eigen::MatrixXd::Zero(p.steps(), p.dofs());
  for (auto _ : state) {
    g.setZero();
    benchmark::DoNotOptimize(e->evaluate(kin, &g));
  }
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
BENCHMARK(BM_EnergyObstacleStatic)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_EnergyObstacleSelf)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_EnergySmooth)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_EnergyDir)->Unit(benchmark::kMicrosecond);

template <class Family>
void BM_Constraint(benchmark::State& state) {
  const auto& p = problem();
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
}
BENCHMARK(BM_Constraint<planner::PositionLimits>)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Constraint<planner::ObstacleClearance>)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Constraint<planner::SelfClearance>)->Unit(benchmark::kMicrosecond);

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

}  // namespace

BENCHMARK_MAIN();
