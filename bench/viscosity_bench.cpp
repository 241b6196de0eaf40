// The implicit viscosity solve (kernels/viscosity_solve.h) on the reference dam break
// after 10 inviscid steps of 1/60 s (the liquid splashing against the walls), one
// substep of dt = 1/60 s. Args: dynamic viscosity in mPa s (1, 10, 500, 5000), voxel size
// in mm (80: ~13k particles, 40: ~105k, 20: ~840k) and the preconditioner (0 Jacobi,
// 1 multigrid, 2 auto: the solver's default, kernels/viscosity_solve.h). Counters: PCG
// iterations at the solver's default tolerance (relative residual 1e-6), unknowns, final
// residual, multigrid levels. The workspace is kept between iterations, as a step would
// keep it. Run from a Release build:
//   build/bench/decant_viscosity_bench --benchmark_repetitions=3 --benchmark_report_aggregates_only
#include <benchmark/benchmark.h>

#include <map>
#include <memory>

#include "engine/scenes.h"
#include "engine/simulator.h"
#include "kernels/viscosity_solve.h"

using namespace decant;

namespace {

struct Fixture {
  std::unique_ptr<engine::Simulator> sim;
  kernels::FaceArrays u_star;  // P2G velocities of the last substep plus one gravity update
  double h = 0, dt = 0;
};

Fixture& fixture(int voxel_mm) {
  static std::map<int, std::unique_ptr<Fixture>> cache;
  auto& f = cache[voxel_mm];
  if (!f) {
    f = std::make_unique<Fixture>();
    engine::SceneSetup scene = engine::dam_break(voxel_mm / 1000.0);
    scene.model->viscosity = 0.0;
    f->h = scene.model->voxel_size;
    f->dt = scene.model->step_dt;
    f->sim = std::make_unique<engine::Simulator>(scene.model, std::move(scene.state));
    f->sim->run(10);
    f->u_star = f->sim->state().u_old;
    for (float& v : f->u_star[2]) v += static_cast<float>(-9.81 * f->dt);
  }
  return *f;
}

void BM_ViscositySolve(benchmark::State& bs) {
  const double mu = static_cast<double>(bs.range(0)) * 1e-3;
  Fixture& f = fixture(static_cast<int>(bs.range(1)));
  const engine::FluidState& s = f.sim->state();
  kernels::ViscosityParams p;
  p.h = f.h;
  p.dt = f.dt;
  p.density = 1000.0;
  p.viscosity = mu;
  p.weight = &s.weight;
  kernels::ViscosityOptions opt;
  constexpr kernels::ViscosityPreconditioner kPre[3] = {kernels::ViscosityPreconditioner::kJacobi,
                                                      kernels::ViscosityPreconditioner::kMultigrid,
                                                      kernels::ViscosityPreconditioner::kAuto};
  opt.preconditioner = kPre[bs.range(2)];
  kernels::ViscositySystem ws;
  kernels::ViscosityResult r;
  kernels::FaceArrays u;
  for (auto _ : bs) {
    bs.PauseTiming();
    u = f.u_star;
    bs.ResumeTiming();
    r = kernels::solve_viscosity(s.topology, p, s.phi, s.fraction, s.u_solid, u, opt, ws);
    benchmark::DoNotOptimize(u[0].data());
  }
  bs.counters["iterations"] = r.iterations;
  bs.counters["unknowns"] = static_cast<double>(r.unknowns);
  bs.counters["residual"] = r.residual;
  bs.counters["particles"] = static_cast<double>(s.num_particles());
  bs.counters["levels"] = r.levels;
}
BENCHMARK(BM_ViscositySolve)
    ->ArgsProduct({{1, 10, 500, 5000}, {80, 40, 20}, {0, 1, 2}})
    ->ArgNames({"mu_mPas", "voxel_mm", "precond"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
