// Per-kernel benchmarks of the liquid engine on the reference dam break (issue 3), after
// a few steps so that the liquid is in motion. Arg: voxel size in mm (80: ~13k particles,
// 40: ~105k, 20: ~840k). Run from a Release build:
//   build/bench/decant_engine_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only
#include <benchmark/benchmark.h>

#include <map>
#include <memory>

#include "engine/scenes.h"
#include "engine/simulator.h"
#include "kernels/pressure.h"
#include "kernels/solids.h"
#include "kernels/transfer.h"

using namespace decant;

namespace {

struct Fixture {
  std::unique_ptr<engine::Simulator> sim;
  engine::FluidState s;  // a copy of the developed state, for the kernels alone
  kernels::SolidSet solids;
  double h = 0;
};

Fixture& fixture(int voxel_mm) {
  static std::map<int, std::unique_ptr<Fixture>> cache;
  auto& f = cache[voxel_mm];
  if (!f) {
    f = std::make_unique<Fixture>();
    engine::SceneSetup scene = engine::dam_break(voxel_mm / 1000.0);
    f->h = scene.model->voxel_size;
    f->sim = std::make_unique<engine::Simulator>(scene.model, std::move(scene.state));
    f->sim->run(10);
    const engine::FluidState& st = f->sim->state();
    f->s.position = st.position;
    f->s.velocity = st.velocity;
    f->solids.walls = {true, scene.model->domain->min(), scene.model->domain->max()};
    std::vector<kernels::Int3> cells;
    kernels::particle_cells(f->h, f->s.position, cells);
    f->s.topology.rebuild(cells, 4);
    kernels::bin_particles(f->s.topology, f->h, f->s.position, f->s.velocity, f->s.bins);
    kernels::solid_face_fractions(f->s.topology, f->h, f->solids, f->s.fraction, f->s.u_solid);
    kernels::particles_to_grid(f->s.topology, f->h, f->s.bins, f->s.u, f->s.weight);
    f->s.u_old = f->s.u;
    kernels::liquid_level_set(f->s.topology, f->h, f->s.bins, 0.875 * f->h, f->s.phi);
  }
  return *f;
}

void items(benchmark::State& state, const Fixture& f) {
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(f.s.position.size()));
  state.counters["particles"] = static_cast<double>(f.s.position.size());
}

}  // namespace

static void BM_Step(benchmark::State& state) {
  Fixture& f = fixture(static_cast<int>(state.range(0)));
  for (auto _ : state) f.sim->step();
  state.counters["particles"] = static_cast<double>(f.sim->state().num_particles());
  state.counters["substeps"] = f.sim->state().stats.substeps;
  state.counters["pressure_iterations"] = f.sim->state().stats.pressure_iterations;
}
static void BM_Topology(benchmark::State& state) {
  Fixture& f = fixture(static_cast<int>(state.range(0)));
  std::vector<kernels::Int3> cells;
  for (auto _ : state) {
    kernels::particle_cells(f.h, f.s.position, cells);
    f.s.topology.rebuild(cells, 4);
    kernels::bin_particles(f.s.topology, cells, f.s.position, f.s.velocity, f.s.bins);  // the node's cells, once
  }
  items(state, f);
}
static void BM_SolidFractions(benchmark::State& state) {
  Fixture& f = fixture(static_cast<int>(state.range(0)));
  for (auto _ : state) kernels::solid_face_fractions(f.s.topology, f.h, f.solids, f.s.fraction, f.s.u_solid);
  items(state, f);
}
static void BM_ParticlesToGrid(benchmark::State& state) {
  Fixture& f = fixture(static_cast<int>(state.range(0)));
  for (auto _ : state) kernels::particles_to_grid(f.s.topology, f.h, f.s.bins, f.s.u, f.s.weight);
  items(state, f);
}
static void BM_LiquidLevelSet(benchmark::State& state) {
  Fixture& f = fixture(static_cast<int>(state.range(0)));
  for (auto _ : state) kernels::liquid_level_set(f.s.topology, f.h, f.s.bins, 0.875 * f.h, f.s.phi);
  items(state, f);
}
static void BM_Pressure(benchmark::State& state) {
  Fixture& f = fixture(static_cast<int>(state.range(0)));
  kernels::PressureOptions o;
  o.preconditioner = state.range(1) ? kernels::Preconditioner::kJacobi : kernels::Preconditioner::kMultigrid;
  kernels::PressureResult r;
  for (auto _ : state) {
    state.PauseTiming();
    kernels::FaceArrays u = f.s.u_old;
    for (auto& x : u[2]) x -= static_cast<float>(9.81 / 60);
    state.ResumeTiming();
    r = kernels::project(f.s.topology, f.s.phi, f.s.fraction, f.s.u_solid, u, f.s.pressure, f.s.valid, o, f.s.pressure_ws);
  }
  items(state, f);
  state.counters["iterations"] = r.iterations;
  state.counters["unknowns"] = static_cast<double>(r.unknowns);
  state.counters["tolerance"] = o.tolerance;
}
static void BM_Extrapolate(benchmark::State& state) {
  Fixture& f = fixture(static_cast<int>(state.range(0)));
  kernels::PressureOptions o;
  kernels::FaceArrays u = f.s.u_old;
  kernels::project(f.s.topology, f.s.phi, f.s.fraction, f.s.u_solid, u, f.s.pressure, f.s.valid, o, f.s.pressure_ws);
  const kernels::FaceFlags valid0 = f.s.valid;
  for (auto _ : state) {
    state.PauseTiming();
    kernels::FaceFlags v = valid0;
    state.ResumeTiming();
    kernels::extrapolate_velocity(f.s.topology, u, v, 3);
  }
  items(state, f);
}
static void BM_GridToParticles(benchmark::State& state) {
  Fixture& f = fixture(static_cast<int>(state.range(0)));
  std::vector<kernels::Vec3f> v = f.s.velocity, gv(v.size());
  for (auto _ : state)
    kernels::grid_to_particles(f.s.topology, f.h, f.s.bins, f.s.u, f.s.u_old, 0.97f, f.s.position, v, gv);
  items(state, f);
}
static void BM_Advect(benchmark::State& state) {
  Fixture& f = fixture(static_cast<int>(state.range(0)));
  std::vector<kernels::Vec3f> gv(f.s.position.size());
  for (auto _ : state) {
    std::vector<kernels::Vec3f> p = f.s.position;
    kernels::advect_rk2(f.s.topology, f.h, f.s.u, f.s.u_old, 1.0 / 600, f.s.bins, gv, p);
  }
  items(state, f);
}
static void BM_GridToParticlesAdvect(benchmark::State& state) {  // the engine's node: both in one pass
  Fixture& f = fixture(static_cast<int>(state.range(0)));
  std::vector<kernels::Vec3f> v = f.s.velocity, prev(v.size());
  for (auto _ : state) {
    std::vector<kernels::Vec3f> p = f.s.position;
    kernels::grid_to_particles_advect(f.s.topology, f.h, f.s.bins, f.s.u, f.s.u_old, 0.97f, 1.0 / 600, nullptr,
                                      nullptr, p, v, prev);
  }
  items(state, f);
}
static void BM_PushOut(benchmark::State& state) {
  Fixture& f = fixture(static_cast<int>(state.range(0)));
  std::vector<kernels::Vec3f> p = f.s.position, v = f.s.velocity;
  for (auto _ : state) kernels::push_out_of_solids(f.solids, 0.1 * f.h, p, v);
  items(state, f);
}

// The size sweep: voxel 80 / 40 / 20 mm, about 13k / 105k / 840k particles (each size's
// fixture is built once, on first use). items_per_second is particles per second.
void sizes(benchmark::internal::Benchmark* b) {
  for (int voxel_mm : {80, 40, 20}) b->Arg(voxel_mm);
}
void sizes_and_preconditioners(benchmark::internal::Benchmark* b) {
  for (int voxel_mm : {80, 40, 20})
    for (int jacobi : {0, 1}) b->Args({voxel_mm, jacobi});
}

BENCHMARK(BM_Step)->Apply(sizes)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Topology)->Apply(sizes)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SolidFractions)->Apply(sizes)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ParticlesToGrid)->Apply(sizes)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_LiquidLevelSet)->Apply(sizes)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Pressure)->Apply(sizes_and_preconditioners)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Extrapolate)->Apply(sizes)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_GridToParticles)->Apply(sizes)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Advect)->Apply(sizes)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_GridToParticlesAdvect)->Apply(sizes)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_PushOut)->Apply(sizes)->Unit(benchmark::kMillisecond)->UseRealTime();

BENCHMARK_MAIN();
