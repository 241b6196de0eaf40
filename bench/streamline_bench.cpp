// The streamline analysis of one pass (planner/streamline_analysis.h): time per frame and
// the memory it holds, for the paper's 60k particles over N = 1501 frames. Each particle
// rests, falls freely for 30 steps at a start that varies with its id, then rests again.
//   build/bench/decant_streamline_bench --benchmark_repetitions=3
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "planner/streamline_analysis.h"

using namespace decant::planner;

static void BM_StreamlinePass(benchmark::State& state) {
  const std::size_t L = static_cast<std::size_t>(state.range(0));
  const int N = 1501;
  std::vector<Eigen::Vector3f> x(L), x0(L);
  std::vector<std::int64_t> id(L);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-0.05f, 0.05f);
  for (std::size_t j = 0; j < L; ++j) {
    id[j] = static_cast<std::int64_t>(j);
    x0[j] = Eigen::Vector3f(u(rng), u(rng), 0.3f + u(rng));
  }
  std::size_t bytes = 0;
  for (auto _ : state) {
    StreamlineAnalyser a(StreamlineParams{}, L);
    for (int i = 0; i < N; ++i) {
      for (std::size_t j = 0; j < L; ++j) {
        const int start = 200 + static_cast<int>(j % 1000);
        const float t = static_cast<float>(std::max(0, std::min(i, start + 30) - start)) * 0.01f;
        x[j] = x0[j] + Eigen::Vector3f(0.5f * t, 0, -4.905f * t * t);
      }
      a.add_frame(i, x, id, Eigen::Isometry3d::Identity());
    }
    bytes = a.memory_bytes();
    benchmark::DoNotOptimize(a.valid_count());
  }
  state.counters["bytes_per_particle"] = static_cast<double>(bytes) / static_cast<double>(L);
  state.counters["MB"] = static_cast<double>(bytes) / 1e6;
  state.SetItemsProcessed(state.iterations() * static_cast<long>(L) * N);
}
BENCHMARK(BM_StreamlinePass)->Arg(10000)->Arg(60000)->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
