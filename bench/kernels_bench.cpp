// Per-kernel benchmarks with size sweeps (STYLE.md item 10).
#include <benchmark/benchmark.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <atomic>
#include <chrono>
#include <thread>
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

// What moving data between the two cores costs, the machine's baseline for the kernels'
// 2-thread scaling (session 13: on this VM the pressure solve, a few hundred phases over
// ~2 MB per call, ran as fast on 2 threads as on 1 at times, though its chunks are
// balanced). Two std::threads (not TBB's) so that the OS places them on two cores.
//
// BM_CoreHandoff: one-way latency of handing a cache line to the other thread and back
// (s_per_handoff: half a round trip).
static void BM_CoreHandoff(benchmark::State& state) {
  alignas(64) std::atomic<long> flag{0};
  std::atomic<bool> stop{false};
  std::thread other([&] {
    for (long i = 1;; i += 2) {
      while (flag.load(std::memory_order_acquire) != i)
        if (stop.load(std::memory_order_relaxed)) return;
      flag.store(i + 1, std::memory_order_release);
    }
  });
  long next = 0;
  for (auto _ : state) {
    flag.store(next + 1, std::memory_order_release);  // hand over, wait for it back
    while (flag.load(std::memory_order_acquire) != next + 2) {
    }
    next += 2;
  }
  stop = true;
  other.join();
  state.counters["s_per_handoff"] =
      benchmark::Counter(2, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_CoreHandoff)->UseRealTime();

// BM_MigratedPass/KB/alternate: a read-modify-write pass over KB kilobytes of doubles
// (what a CG vector update does), each pass on the thread after the one before it
// (alternate = 1: the data comes from the other core's cache) or always on the same
// thread (0). The ratio of the two is what a phase pays for rows that changed core.
static void BM_MigratedPass(benchmark::State& state) {
  std::vector<double> v(static_cast<std::size_t>(state.range(0)) * 1024 / sizeof(double), 1.0);
  const bool alternate = state.range(1) != 0;
  std::atomic<long> turn{0};  // even: this thread's pass, odd: the other's
  std::atomic<bool> stop{false};
  // Streaming (vectorised, no reduction): a summed pass is bound by its add chain's
  // latency, which hides the memory's cost.
  auto pass = [&v] {
    for (double& x : v) x = 0.5 * x + 1.0;
    benchmark::DoNotOptimize(v.data());
    benchmark::ClobberMemory();
  };
  std::thread other([&] {
    for (long t = 1;; t += 2) {
      while (turn.load(std::memory_order_acquire) != t)
        if (stop.load(std::memory_order_relaxed)) return;
      if (alternate) pass();
      turn.store(t + 1, std::memory_order_release);
    }
  });
  long t = 0;
  for (auto _ : state) {
    pass();
    turn.store(t + 1, std::memory_order_release);
    while (turn.load(std::memory_order_acquire) != t + 2) {
    }
    t += 2;
    if (!alternate) pass();  // both passes here: the same work per iteration
  }
  stop = true;
  other.join();
  state.SetBytesProcessed(state.iterations() * 2 * static_cast<int64_t>(v.size() * sizeof(double)));
  state.counters["s_per_pass"] =
      benchmark::Counter(2, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_MigratedPass)->Args({512, 0})->Args({512, 1})->Args({64, 0})->Args({64, 1})->UseRealTime();

BENCHMARK_MAIN();
