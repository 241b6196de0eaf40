#include "kernels/parallel_phases.h"

#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <thread>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif

namespace decant::kernels {
namespace {

inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  _mm_pause();
#endif
}

// Spin a little (a phase of the solve is tens of microseconds and the program's serial
// code between phases a few), then yield so that a preempted or busy participant, or
// another thread of the process, gets the core.
template <class Pred>
void wait_until(Pred&& ready) {
  for (int k = 0; k < 512; ++k) {
    if (ready()) return;
    cpu_relax();
  }
  while (!ready()) std::this_thread::yield();
}

constexpr uint64_t kLow16 = 0xffff;

}  // namespace

int PhaseTeam::available(int cap) {
  int p = tbb::this_task_arena::max_concurrency();
  p = std::min<int>(p, static_cast<int>(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism)));
  if (cap > 0) p = std::min(p, cap);
  return std::max(p, 1);
}

bool PhaseTeam::claim(std::size_t& c, bool front) {
  uint64_t v = state_.load(std::memory_order_acquire);
  for (;;) {
    const uint64_t f = (v >> 16) & kLow16, b = v & kLow16;
    if (f >= b) return false;
    const uint64_t next = front ? v + (uint64_t{1} << 16) : v - 1;
    if (state_.compare_exchange_weak(v, next, std::memory_order_acq_rel, std::memory_order_acquire)) {
      c = static_cast<std::size_t>(front ? f : b - 1);
      return true;
    }
  }
}

void PhaseTeam::run_chunk(Fn fn, void* ctx, std::size_t c) {
  if (!failed_.load(std::memory_order_relaxed)) {
    try {
      fn(ctx, c);
    } catch (...) {
      bool expected = false;
      if (failed_.compare_exchange_strong(expected, true)) error_ = std::current_exception();
    }
  }
  done_.fetch_add(1, std::memory_order_release);
}

void PhaseTeam::publish_and_run(std::size_t nchunks, Fn fn, void* ctx) {
  DECANT_CHECK(nchunks <= kMaxChunks, "PhaseTeam::run: at most ", kMaxChunks, " chunks in a phase, got ", nchunks);
  // Every chunk of the previous phase is done (its done-count was reached), so no helper
  // reads fn_/ctx_ now: they are read only after a successful claim of the new epoch.
  fn_ = fn;
  ctx_ = ctx;
  done_.store(0, std::memory_order_relaxed);
  ++epoch_;
  state_.store(word(epoch_, 0, nchunks), std::memory_order_release);
  std::size_t c;
  while (claim(c, true)) run_chunk(fn, ctx, c);
  // Only chunks a running helper has claimed are outstanding.
  wait_until([&] { return done_.load(std::memory_order_acquire) == nchunks; });
  if (failed_.load(std::memory_order_acquire)) {
    std::exception_ptr e = error_;
    error_ = nullptr;
    failed_.store(false, std::memory_order_relaxed);
    std::rethrow_exception(e);
  }
}

void PhaseTeam::help() {
  std::size_t c;
  for (;;) {
    // Read before the claim: a phase published between a failed claim and this read
    // would otherwise look "seen" and be missed until the next one.
    const uint64_t seen = state_.load(std::memory_order_acquire);
    if (claim(c, false)) {
      // The claim succeeded in the current epoch: the program cannot publish the next
      // phase (and overwrite fn_/ctx_) before this chunk is counted done.
      run_chunk(fn_, ctx_, c);
      helper_chunks_.fetch_add(1, std::memory_order_relaxed);
      continue;
    }
    if (stop_.load(std::memory_order_acquire)) return;
    wait_until([&] {
      return stop_.load(std::memory_order_acquire) || state_.load(std::memory_order_acquire) != seen;
    });
  }
}

void PhaseTeam::finish() { stop_.store(true, std::memory_order_release); }

}  // namespace decant::kernels
