// Per-kernel benchmarks with size sweeps (STYLE.md item 10).
#include <benchmark/benchmark.h>

#include <vector>

#include "kernels/finite.h"

static void BM_CountNonFinite(benchmark::State& state) {
  std::vector<float> v(static_cast<std::size_t>(state.range(0)), 1.0f);
  for (auto _ : state) benchmark::DoNotOptimize(decant::kernels::count_non_finite(std::span<const float>(v)));
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_CountNonFinite)->RangeMultiplier(10)->Range(10000, 10000000);

BENCHMARK_MAIN();
