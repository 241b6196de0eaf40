#include "planner/streamline_analysis.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <vector>

#include "kernels/error.h"

using namespace decant::planner;

namespace {

const Eigen::Vector3d kG(0, 0, -9.81);
constexpr double kDt = 0.01;

// A synthetic streamline: rest (or container-borne motion) until `start`, a free-fall
// parabola from there for `flight` steps, then rest where it landed.
struct Synthetic {
  int start, flight;
  Eigen::Vector3d x0, v0;
  bool tangent;  // true: before S2 the particle moves on a straight line at v0 (C1 hand-over)
  Eigen::Vector3d at(int i) const {
    if (i < start) {
      if (!tangent) return x0;
      return x0 + v0 * ((i - start) * kDt);
    }
    const int k = std::min(i, start + flight) - start;
    const double t = k * kDt;
    return x0 + v0 * t + 0.5 * kG * t * t;
  }
};

}  // namespace

TEST(FreeFallFit, RecoversExactParabola) {
  // Exact data: the fit must reproduce v0 and c0 to rounding. 1e-8 m: the normal
  // equations lose ~1e-7 of relative precision over a 0.2 s window (condition ~1e8), still
  // far below any physical scale (particles are mm-sized).
  std::vector<Eigen::Vector3d> x;
  std::vector<double> t;
  const Eigen::Vector3d v0(0.3, -0.2, 1.0), c0(1, 2, 3);
  for (int k = 0; k < 20; ++k) {
    t.push_back(0.5 + k * kDt);
    x.push_back(c0 + v0 * t.back() + 0.5 * kG * t.back() * t.back());
  }
  Eigen::Vector3d v, c;
  EXPECT_LT(free_fall_fit_rms(x, t, kG, &v, &c), 1e-8);
  EXPECT_LT((v - v0).norm(), 1e-6);
  EXPECT_LT((c - c0).norm(), 1e-6);
}

TEST(FreeFallFit, RestingLiquidDoesNotFit) {
  // A particle at rest over L = 0.2 s: RMS 0.0745 * ½|g| * L² = 14.6 mm in the continuous
  // limit (header note); 21 discrete samples give 16.0 mm (the discrete residual of t²
  // after a linear fit is larger by ~(K+1)/(K-1)·…). Lower bound exact, upper within 12%.
  std::vector<Eigen::Vector3d> x(21, Eigen::Vector3d(0, 0, 0.1));
  std::vector<double> t;
  for (int k = 0; k < 21; ++k) t.push_back(k * kDt);
  const double rms = free_fall_fit_rms(x, t, kG), limit = 0.0745 * 0.5 * 9.81 * 0.04;
  EXPECT_GT(rms, limit);
  EXPECT_LT(rms, 1.12 * limit);
}

TEST(StreamlineParams, RejectsWindowTooShortForEpsilon) {
  StreamlineParams p;
  p.window = 8;  // 0.07 s: resting liquid would fit within 1.8 mm < 1.5 ε
  try {
    p.validate();
    FAIL();
  } catch (const decant::Error& e) {
    EXPECT_NE(std::string(e.what()).find("too short"), std::string::npos) << e.what();
  }
}

// Runs the analyser over synthetic particles whose ids are shuffled in every frame.
static std::vector<FreeFlight> analyse(const std::vector<Synthetic>& s, int steps, double noise,
                                       int batch = 1, std::vector<std::vector<Eigen::Vector3d>>* curves = nullptr,
                                       int history = 0) {
  StreamlineParams p;
  p.batch = batch;
  p.history = history;
  StreamlineAnalyser analyser(p, s.size());
  StreamlineAnalyser* a = &analyser;
  std::mt19937 rng(42);
  std::normal_distribution<double> n(0.0, noise);
  std::vector<std::int64_t> ids(s.size());
  std::iota(ids.begin(), ids.end(), 0);
  for (int i = 0; i < steps; ++i) {
    std::shuffle(ids.begin(), ids.end(), rng);
    std::vector<Eigen::Vector3f> pos(s.size());
    for (std::size_t k = 0; k < s.size(); ++k) {
      Eigen::Vector3d x = s[static_cast<std::size_t>(ids[k])].at(i);
      if (noise > 0) x += Eigen::Vector3d(n(rng), n(rng), n(rng));
      pos[k] = x.cast<float>();
    }
    a->add_frame(i, pos, ids, Eigen::Isometry3d::Identity());
  }
  a->flush();
  EXPECT_EQ(a->frames(), steps);
  std::vector<FreeFlight> out;
  for (std::size_t j = 0; j < s.size(); ++j) {
    out.push_back(a->flight(j));
    if (curves) curves->push_back(a->curve_in_world(j));
  }
  return out;
}

// Batched analysis (StreamlineParams::batch: B frames per particle at a time, as the
// planning loop runs it) finds exactly the flights and curves of frame-by-frame analysis:
// the same operations per particle in the same order. Batches of 16 and 7 (not dividing
// the 140 frames: the last batch is partial), with noise, on the start-finding test's
// particles plus resting ones; a history short enough that backward growth reaches the
// end of the ring (where a batch must not have overwritten it).
TEST(StreamlineAnalysis, BatchedFramesGiveTheSameFlightsBitForBit) {
  std::vector<Synthetic> s;
  for (int k = 0; k < 40; ++k)
    s.push_back({30 + k, 25 + (k % 7), Eigen::Vector3d(0.1 * k, 0.0, 1.0),
                 Eigen::Vector3d(0.4 + 0.02 * k, 0.1, 0.1), k % 2 == 1});
  for (int k = 0; k < 5; ++k) s.push_back({1000, 10, Eigen::Vector3d(0, 0.1 * k, 0.2), Eigen::Vector3d(0, 0, 0), false});
  for (int history : {0, 24}) {  // default 4K; 24 = K + 3 (backward growth hits the ring's end)
  std::vector<std::vector<Eigen::Vector3d>> c1;
  const auto f1 = analyse(s, 140, 2e-4, 1, &c1, history);
  int valid = 0;
  for (const auto& f : f1) valid += f.valid;
  EXPECT_GE(valid, 40);  // the comparison is not between empty analyses
  for (int batch : {16, 7}) {
    std::vector<std::vector<Eigen::Vector3d>> cb;
    const auto fb = analyse(s, 140, 2e-4, batch, &cb, history);
    for (std::size_t j = 0; j < s.size(); ++j) {
      SCOPED_TRACE("batch " + std::to_string(batch) + " particle " + std::to_string(j));
      EXPECT_EQ(fb[j].valid, f1[j].valid);
      EXPECT_EQ(fb[j].start, f1[j].start);
      EXPECT_EQ(fb[j].end, f1[j].end);
      EXPECT_EQ(fb[j].error, f1[j].error);  // bitwise
      EXPECT_EQ(fb[j].growing, f1[j].growing);
      EXPECT_EQ(cb[j], c1[j]);
    }
  }
  }
}

TEST(StreamlineAnalysis, FindsStartWithinOneStep) {
  // The test: a parabola preceded and followed by other motion, with noise
  // (σ = 0.2 mm per axis, about the jitter of FLIP particles in a calm stream). Both a
  // velocity jump (rest -> flight) and a tangential hand-over (straight line -> flight).
  std::vector<Synthetic> s;
  for (int k = 0; k < 40; ++k) {
    const bool tangent = k % 2 == 1;
    s.push_back({30 + k, 25 + (k % 7), Eigen::Vector3d(0.1 * k, 0.0, 1.0),
                 Eigen::Vector3d(0.4 + 0.02 * k, 0.1, 0.1), tangent});
  }
  for (double noise : {0.0, 2e-4}) {
    auto f = analyse(s, 140, noise);
    for (std::size_t j = 0; j < s.size(); ++j) {
      ASSERT_TRUE(f[j].valid) << "particle " << j << " noise " << noise;
      EXPECT_LE(std::abs(f[j].start - s[j].start), 1)
          << "particle " << j << " noise " << noise << " tangent " << s[j].tangent
          << " found " << f[j].start << " true " << s[j].start;
      EXPECT_LE(std::abs(f[j].end - (s[j].start + s[j].flight)), 1)
          << "particle " << j << " noise " << noise << " found end " << f[j].end;
      EXPECT_FALSE(f[j].growing);
    }
  }
}

TEST(StreamlineAnalysis, RestOnlyParticlesHaveNoFreeFlight) {
  std::vector<Synthetic> s(5, Synthetic{1000, 10, Eigen::Vector3d(0, 0, 0.2), Eigen::Vector3d(0, 0, 0), false});
  auto f = analyse(s, 120, 1e-4);
  for (const auto& x : f) EXPECT_FALSE(x.valid);
}

TEST(StreamlineAnalysis, CurveInContainerFrameUndoesThePose) {
  // Container translated by (1,0,0) and turned 90° about z at every step: the stored
  // curve, mapped back through the pose at the start of S2, is the world curve.
  StreamlineParams p;
  StreamlineAnalyser a(p, 1);
  Synthetic s{30, 25, Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0.5, 0, 0), false};
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.translate(Eigen::Vector3d(1, 0, 0)).rotate(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  std::vector<std::int64_t> id{0};
  for (int i = 0; i < 80; ++i) {
    std::vector<Eigen::Vector3f> x{s.at(i).cast<float>()};
    a.add_frame(i, x, id, pose);
  }
  ASSERT_TRUE(a.flight(0).valid);
  auto local = a.curve_in_container(0);
  auto world = a.curve_in_world(0);
  ASSERT_EQ(local.size(), world.size());
  ASSERT_GE(local.size(), 20u);
  for (std::size_t k = 0; k < local.size(); ++k) EXPECT_LT((pose * local[k] - world[k]).norm(), 1e-12);
  // The first curve point is the particle's position at the start of S2 (float storage).
  EXPECT_LT((world[0] - s.at(a.flight(0).start)).norm(), 1e-6);
}

TEST(StreamlineAnalysis, SettledParticlesAreReportedOnce) {
  std::vector<Synthetic> s{{20, 25, Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0.5, 0, 0), false},
                           {60, 25, Eigen::Vector3d(0, 1, 1), Eigen::Vector3d(0.5, 0, 0), false}};
  StreamlineParams p;
  StreamlineAnalyser a(p, 2);
  std::vector<std::int64_t> ids{0, 1};
  std::vector<std::size_t> settled;
  int settled0_at = -1;
  for (int i = 0; i < 120; ++i) {
    std::vector<Eigen::Vector3f> x{s[0].at(i).cast<float>(), s[1].at(i).cast<float>()};
    a.add_frame(i, x, ids, Eigen::Isometry3d::Identity());
    for (auto id : a.take_settled()) {
      settled.push_back(id);
      if (id == 0) settled0_at = i;
    }
  }
  EXPECT_EQ(settled, (std::vector<std::size_t>{0, 1}));
  // Particle 0 lands at step 45; it is settled one step later, long before the pass ends.
  EXPECT_LE(settled0_at, 47);
}

TEST(StreamlineAnalysis, ParallelDeterminism) {
  std::vector<Synthetic> s;
  for (int k = 0; k < 3000; ++k)
    s.push_back({20 + k % 50, 20 + k % 9, Eigen::Vector3d(0.001 * k, 0, 1), Eigen::Vector3d(0.5, 0.01 * (k % 5), 0.2), k % 3 == 0});
  std::vector<FreeFlight> one, two;
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    one = analyse(s, 100, 2e-4);
  }
  two = analyse(s, 100, 2e-4);
  for (std::size_t j = 0; j < s.size(); ++j) {
    EXPECT_EQ(one[j].start, two[j].start);
    EXPECT_EQ(one[j].end, two[j].end);
    EXPECT_EQ(one[j].error, two[j].error);  // bitwise: per-particle work is sequential
  }
}

TEST(StreamlineAnalysis, RejectsBadFrames) {
  StreamlineParams p;
  StreamlineAnalyser a(p, 2);
  std::vector<Eigen::Vector3f> x(2, Eigen::Vector3f::Zero());
  std::vector<std::int64_t> ids{0, 5};
  EXPECT_THROW(a.add_frame(0, x, ids, Eigen::Isometry3d::Identity()), decant::Error);
  std::vector<std::int64_t> ok{0, 1};
  EXPECT_THROW(a.add_frame(3, x, ok, Eigen::Isometry3d::Identity()), decant::Error);
}
