#include "kernels/parallel_phases.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>
#include <tbb/task_group.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <thread>
#include <vector>

#include "kernels/det_sum.h"

using decant::kernels::det_sum;
using decant::kernels::PhaseTeam;
using decant::kernels::run_phases;

namespace {

// Runs f inside an arena of `p` threads (TBB may create up to p - 1 workers).
template <class F>
void in_arena(int p, F&& f) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(p));
  tbb::task_arena arena(p);
  arena.execute(f);
}

// 40 phases of 1..40 chunks (some of one chunk, which run inline). Each chunk counts its
// runs; a chunk of phase k checks that phase k-1 was complete when phase k started
// (`completed` is written by the program between phases).
struct OrderCheck {
  static constexpr int kPhases = 40;
  std::vector<std::vector<std::atomic<int>>> runs;
  std::atomic<int> order_errors{0};
  int completed = -1;  // the last phase whose run() returned; written by the program only
  std::size_t helper_chunks = 0;
  OrderCheck() : runs(kPhases) {
    for (int k = 0; k < kPhases; ++k) runs[static_cast<std::size_t>(k)] = std::vector<std::atomic<int>>(static_cast<std::size_t>(k % 13 + 1));
  }
  void program(PhaseTeam& team) {
    for (int k = 0; k < kPhases; ++k) {
      auto& r = runs[static_cast<std::size_t>(k)];
      team.run(r.size(), [&, k](std::size_t c) {
        if (completed != k - 1) order_errors.fetch_add(1);
        // A little work so that helpers get a share.
        volatile double x = 0;
        for (int i = 0; i < 2000; ++i) x = x + std::sqrt(static_cast<double>(i + c));
        r[c].fetch_add(1);
      });
      completed = k;
    }
    helper_chunks = team.helper_chunks();
  }
  void expect_each_chunk_once() const {
    EXPECT_EQ(order_errors.load(), 0);
    for (int k = 0; k < kPhases; ++k)
      for (std::size_t c = 0; c < runs[static_cast<std::size_t>(k)].size(); ++c)
        EXPECT_EQ(runs[static_cast<std::size_t>(k)][c].load(), 1) << "phase " << k << " chunk " << c;
  }
};

// Terms whose sum depends on the order of addition (cancellation across magnitudes).
double term(std::size_t i) { return std::sin(0.37 * static_cast<double>(i)) * std::pow(10.0, static_cast<double>(i % 9) - 4.0); }

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

}  // namespace

TEST(ParallelPhases, PhasesRunInOrderAndEachChunkOnce) {
  for (int p : {1, 2, 4}) {
    SCOPED_TRACE(p);
    OrderCheck check;
    in_arena(p, [&] { run_phases(true, [&](PhaseTeam& t) { check.program(t); }); });
    check.expect_each_chunk_once();
  }
  OrderCheck serial;  // only the caller
  run_phases(false, [&](PhaseTeam& t) { serial.program(t); });
  serial.expect_each_chunk_once();
  EXPECT_EQ(serial.helper_chunks, 0u);
}

// The fixed-chunk sum is bitwise det_sum's, for any team size and for sizes around the
// chunk boundaries.
TEST(ParallelPhases, SumIsBitwiseDetSum) {
  for (std::size_t n : {std::size_t{0}, std::size_t{1}, std::size_t{4095}, std::size_t{4096}, std::size_t{4097},
                        std::size_t{18327}, std::size_t{100000}}) {
    const double ref = det_sum(n, false, term);
    ASSERT_TRUE(same_bits(ref, det_sum(n, true, term)));
    for (int p : {1, 2, 4}) {
      double s = -1;
      in_arena(p, [&] { run_phases(true, [&](PhaseTeam& t) { s = t.sum(n, term); }); });
      EXPECT_TRUE(same_bits(s, ref)) << "n " << n << " participants " << p << ": " << s << " vs " << ref;
    }
    double s = -1;
    run_phases(false, [&](PhaseTeam& t) { s = t.sum(n, term); });
    EXPECT_TRUE(same_bits(s, ref));
  }
}

// for_chunks covers [0, n) exactly once whatever the chunk (including the last short one).
TEST(ParallelPhases, ForChunksCoversTheRangeOnce) {
  in_arena(2, [&] {
    run_phases(true, [&](PhaseTeam& t) {
      for (std::size_t n : {std::size_t{1}, std::size_t{1000}, std::size_t{1025}, std::size_t{9000}})
        for (std::size_t chunk : {std::size_t{1}, std::size_t{7}, std::size_t{1024}, std::size_t{5000}}) {
          std::vector<int> hits(n, 0);
          t.for_chunks(n, chunk, [&](std::size_t b, std::size_t e) {
            for (std::size_t i = b; i < e; ++i) ++hits[i];
          });
          for (std::size_t i = 0; i < n; ++i) ASSERT_EQ(hits[i], 1) << "n " << n << " chunk " << chunk << " i " << i;
        }
    });
  });
}

// No helper can start in an arena of one thread: the program runs every chunk and returns.
TEST(ParallelPhases, NoHangInAnArenaOfOne) {
  OrderCheck check;
  tbb::task_arena one(1);
  one.execute([&] { run_phases(true, [&](PhaseTeam& t) { check.program(t); }, 4); });
  check.expect_each_chunk_once();
  EXPECT_EQ(check.helper_chunks, 0u);
}

// The arena's other thread is busy (a task that waits for the program to finish): the
// helper task cannot start before the program ends; the program must not wait for it.
TEST(ParallelPhases, NoHangWhenTheOtherThreadIsBusy) {
  OrderCheck check;
  in_arena(2, [&] {
    std::atomic<bool> busy_started{false}, release{false};
    tbb::task_group busy;
    busy.run([&] {
      busy_started = true;
      while (!release) std::this_thread::yield();
    });
    // Give the other thread the busy task (up to 2 s; the test is valid either way: if
    // the busy task has not started, it is queued before the helper).
    const auto t0 = std::chrono::steady_clock::now();
    while (!busy_started && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(2)) std::this_thread::yield();
    if (busy_started) {
      run_phases(true, [&](PhaseTeam& t) { check.program(t); });
    } else {
      release = true;  // the worker never came: run the program, then the busy task returns at once
      run_phases(true, [&](PhaseTeam& t) { check.program(t); });
    }
    release = true;
    busy.wait();
  });
  check.expect_each_chunk_once();
}

// An exception from a chunk (on any participant) leaves run() after the phase's other
// chunks are done, and run_phases stops its helpers.
TEST(ParallelPhases, ChunkExceptionIsRethrownWithoutAHang) {
  for (int p : {1, 2}) {
    in_arena(p, [&] {
      std::atomic<int> after{0};
      EXPECT_THROW(run_phases(true,
                              [&](PhaseTeam& t) {
                                t.run(8, [&](std::size_t c) {
                                  if (c == 5) throw std::runtime_error("chunk 5");
                                });
                                after = 1;  // not reached
                              }),
                   std::runtime_error);
      EXPECT_EQ(after.load(), 0);
    });
  }
}
