// @file parallel_phases.h
// @brief run_phases(threaded, program): one parallel region for a sequence of short
//        data-parallel phases (the passes of a CG iteration, the sweeps of a V-cycle)
//        instead of one tbb::parallel_for fork/join per pass.
//
// Why: the pressure solve of the dam break (voxel 0.04 m, ~18k rows, 4 multigrid levels of
// 18k / 3.2k / 630 / 147 rows) ran ~139 parallel loops per solve (8 CG iterations x ~17:
// 5 in CG, ~11 per V-cycle), each a few tens of microseconds of work. Measured
// (bench/kernels_bench.cpp, 2 chunks of 30 us, 64 loops back to back, 2 threads):
// tbb::parallel_for 32.7 us per loop, 40.1 us with 5 us of serial code between loops
// (2.7-5 us of overhead each), a phase here 31.6 us (1.6 us); an empty phase 0.4 us. On
// the dam break (2 threads, 4 alternating pairs, load 2.9-3.4) the pressure node went from
// 8.3-10.2 ms to 7.0-7.9 ms. The calling thread (the "program") runs the
// serial code and publishes each phase; up to P - 1 helper tasks (P = the arena's
// concurrency) stay in the region between phases and claim the phase's fixed chunks with
// an atomic counter; a phase is complete when its done-count reaches its chunk count.
//
// No deadlock, whatever TBB does with the helpers: the program claims chunks itself and
// waits only for chunks that a RUNNING helper has claimed; a helper that never starts
// (busy arena, concurrency 1) leaves every chunk to the program, and once the program has
// finished a helper that starts late returns at once. Never a barrier that assumes P
// threads exist.
//
// Determinism: a phase's chunks are fixed by the program (not by who runs them), so any
// per-chunk result (sum_phase's partial sums, in det_sum's fixed 4096-term chunks) is
// the same for 1, 2 or P participants, and equal to det_sum's.
//
// Rules for the program: only the program calls run/for_chunks/sum; every participant
// runs chunk bodies only; chunk bodies and the program's code inside run_phases call no
// TBB algorithm (a nested TBB wait on the program's thread could pick up its own helper
// task, which would then wait for the program: a deadlock). Helpers spin briefly, then
// yield, between phases: keep the serial code between phases short.
#pragma once

#include <tbb/task_group.h>

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <type_traits>
#include <vector>

#include "kernels/det_sum.h"
#include "kernels/error.h"

namespace decant::kernels {

class PhaseTeam {
 public:
  // Most chunks in one phase (they are counted in 16 bits of the shared state word).
  static constexpr std::size_t kMaxChunks = 0xffff;

  explicit PhaseTeam(int participants) : participants_(participants < 1 ? 1 : participants) {}
  PhaseTeam(const PhaseTeam&) = delete;
  PhaseTeam& operator=(const PhaseTeam&) = delete;

  // The participants this team was started with (the program and its helpers; a helper
  // may never actually start).
  int participants() const { return participants_; }
  // How many participants run_phases would use now: the arena's concurrency, capped by
  // tbb::global_control's max_allowed_parallelism and by `cap` (0: no cap).
  static int available(int cap = 0);

  // Runs body(c) for every chunk c in [0, nchunks), each exactly once, across the team;
  // returns when all have run. An exception from a chunk is rethrown here (the first one;
  // later chunks of the phase are skipped).
  template <class Body>
  void run(std::size_t nchunks, Body&& body);

  // body(begin, end) over [0, n) in chunks of `chunk` rows (the last one shorter); inline
  // on the program's thread when !parallel (small levels) or n <= chunk. For loops whose
  // result does not depend on the split (elementwise, red-black sweeps).
  template <class Body>
  void for_chunks(std::size_t n, std::size_t chunk, Body&& body, bool parallel = true);

  // The sum of f(i) over [0, n): bitwise det_sum(n, threaded, f) (the same fixed chunks
  // of kDetSumChunk terms, each in index order, then the chunk sums in chunk order).
  template <class F>
  double sum(std::size_t n, F&& f);

  // Phases published (for tests and the benchmark).
  std::size_t phases() const { return phases_; }
  // Chunks run by helpers so far (0 when no helper ever started).
  std::size_t helper_chunks() const { return helper_chunks_.load(std::memory_order_relaxed); }

  // Internal: a helper's loop (run_phases starts it as a TBB task) and the program's end.
  void help();
  void finish();

 private:
  using Fn = void (*)(void*, std::size_t);
  template <class Body>
  static void call(void* ctx, std::size_t c) {
    (*static_cast<std::remove_reference_t<Body>*>(ctx))(c);
  }
  static uint64_t word(uint32_t epoch, std::size_t front, std::size_t back) {
    return (static_cast<uint64_t>(epoch) << 32) | (static_cast<uint64_t>(front) << 16) | static_cast<uint64_t>(back);
  }
  // Claims a chunk of the current phase, the lowest unclaimed one (`front`, the program) or
  // the highest (the helpers); false when none is left. From both ends, so that the
  // program keeps the first rows and a helper the last ones in every phase, as
  // tbb::parallel_for's halving split does: each core finds its rows' matrix and vectors
  // in its own cache from one phase to the next. Claiming in one order from one counter
  // (chunk 0 to the program, 1 to a helper, 2 to the program, ...) made the dam break's
  // pressure node slower on 2 threads than the parallel_for version (8.3-8.9 against
  // 7.1-7.4 ms, 4 alternating pairs, load 1.8).
  bool claim(std::size_t& c, bool front);
  void run_chunk(Fn fn, void* ctx, std::size_t c);
  void publish_and_run(std::size_t nchunks, Fn fn, void* ctx);

  const int participants_;
  // epoch (32 bits) | next chunk from the front (16) | one past the next chunk from the
  // back (16): one word, so that a claim is tied to its phase (a helper still holding an
  // old epoch cannot claim a chunk of the next phase). Chunks [front, back) are unclaimed.
  alignas(64) std::atomic<uint64_t> state_{0};
  alignas(64) std::atomic<uint32_t> done_{0};
  std::atomic<bool> stop_{false};
  std::atomic<bool> failed_{false};
  alignas(64) Fn fn_ = nullptr;  // the phase's body: written before the epoch, read after a claim
  void* ctx_ = nullptr;
  uint32_t epoch_ = 0;
  std::size_t phases_ = 0;
  std::atomic<std::size_t> helper_chunks_{0};
  std::exception_ptr error_;  // written by the participant that set failed_ first
  std::vector<double> part_;  // sum's chunk sums
};

template <class Body>
void PhaseTeam::run(std::size_t nchunks, Body&& body) {
  if (nchunks == 0) return;
  ++phases_;
  if (participants_ <= 1 || nchunks == 1) {
    for (std::size_t c = 0; c < nchunks; ++c) body(c);
    return;
  }
  publish_and_run(nchunks, &call<Body>, const_cast<void*>(static_cast<const void*>(&body)));
}

template <class Body>
void PhaseTeam::for_chunks(std::size_t n, std::size_t chunk, Body&& body, bool parallel) {
  if (n == 0) return;
  if (chunk < 1) chunk = 1;
  if (!parallel || participants_ <= 1 || n <= chunk) {
    body(std::size_t{0}, n);
    return;
  }
  std::size_t nchunks = (n + chunk - 1) / chunk;
  if (nchunks > kMaxChunks) {
    chunk = (n + kMaxChunks - 1) / kMaxChunks;
    nchunks = (n + chunk - 1) / chunk;
  }
  run(nchunks, [&](std::size_t c) {
    const std::size_t b = c * chunk, e = b + chunk < n ? b + chunk : n;
    body(b, e);
  });
}

template <class F>
double PhaseTeam::sum(std::size_t n, F&& f) {
  const std::size_t nchunks = (n + kDetSumChunk - 1) / kDetSumChunk;
  DECANT_CHECK(nchunks <= kMaxChunks, "PhaseTeam::sum: at most ", kMaxChunks * kDetSumChunk, " terms, got ", n);
  part_.resize(nchunks);
  double* part = part_.data();
  run(nchunks, [&](std::size_t c) {
    double s = 0;
    const std::size_t e = (c + 1) * kDetSumChunk < n ? (c + 1) * kDetSumChunk : n;
    for (std::size_t i = c * kDetSumChunk; i < e; ++i) s += f(i);
    part[c] = s;
  });
  double s = 0;
  for (std::size_t c = 0; c < nchunks; ++c) s += part[c];
  return s;
}

// Runs program(team) on the calling thread, with up to P - 1 helpers, P =
// PhaseTeam::available(max_participants) when `threaded`, else 1 (everything inline).
template <class Program>
void run_phases(bool threaded, Program&& program, int max_participants = 0) {
  const int p = threaded ? PhaseTeam::available(max_participants) : 1;
  PhaseTeam team(p);
  if (p <= 1) {
    program(team);
    return;
  }
  tbb::task_group helpers;
  for (int k = 1; k < p; ++k) helpers.run([&team] { team.help(); });
  // The helpers leave on finish(); wait() then only collects them (or runs a helper that
  // never started, which returns at once). Also on an exception from the program.
  struct End {
    PhaseTeam& team;
    tbb::task_group& helpers;
    ~End() {
      team.finish();
      helpers.wait();
    }
  } end{team, helpers};
  program(team);
}

}  // namespace decant::kernels
