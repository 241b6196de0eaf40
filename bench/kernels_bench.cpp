// Per-kernel benchmarks with size sweeps (STYLE.md item 10).
#include <benchmark/benchmark.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <chrono>
#include <vector>

#include "kernels/finite.h"
#include "kernels/parallel_phases.h"

static void BM_CountNonFinite(benchmark::State& state) {
  std::vector<float> v(static_cast<std::size_t>(state.range(0)), 1.0f);
  for (auto _ : state) benchmark::DoNotOptimize(decant::kernels::count_non_finite(std::span<const float>(v)));
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_CountNonFinite)->RangeMultiplier(10)->Range(10000, 10000000);

// What one parallel loop of the pressure solve costs beyond its work (kernels/parallel_phases.h):
// 2 chunks of `range(0)` microseconds each (a busy wait, so the work is the same on any
// core), 64 loops back to back per iteration, as tbb::parallel_for forks or as the phases
// of one run_phases region. Time per loop = the work (on 2 threads: one chunk's time) +
// the overhead. Run with --benchmark_filter='ForkJoin|Phase'.
namespace {
void work_us(long us) {
  if (us <= 0) return;
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < std::chrono::microseconds(us)) {
  }
}
constexpr int kLoops = 64;
}  // namespace

static void BM_ForkJoin(benchmark::State& state) {
  const long us = state.range(0);
  for (auto _ : state)
    for (int k = 0; k < kLoops; ++k)
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, 2, 1),
                        [&](const tbb::blocked_range<std::size_t>& r) {
                          for (std::size_t i = r.begin(); i < r.end(); ++i) work_us(us);
                        });
  state.counters["s_per_loop"] = benchmark::Counter(kLoops, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_ForkJoin)->Arg(0)->Arg(10)->Arg(30)->UseRealTime();

static void BM_Phases(benchmark::State& state) {
  const long us = state.range(0);
  for (auto _ : state)
    decant::kernels::run_phases(true, [&](decant::kernels::PhaseTeam& team) {
      for (int k = 0; k < kLoops; ++k) team.run(2, [&](std::size_t) { work_us(us); });
    });
  state.counters["s_per_loop"] = benchmark::Counter(kLoops, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_Phases)->Arg(0)->Arg(10)->Arg(30)->UseRealTime();

// The same loops with the serial gap the solve has between forks (a few microseconds of
// program code): TBB's idle worker may go to sleep between them.
static void BM_ForkJoinGap(benchmark::State& state) {
  const long us = state.range(0);
  for (auto _ : state)
    for (int k = 0; k < kLoops; ++k) {
      work_us(5);
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, 2, 1),
                        [&](const tbb::blocked_range<std::size_t>& r) {
                          for (std::size_t i = r.begin(); i < r.end(); ++i) work_us(us);
                        });
    }
  state.counters["s_per_loop"] = benchmark::Counter(kLoops, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_ForkJoinGap)->Arg(30)->UseRealTime();

BENCHMARK_MAIN();
