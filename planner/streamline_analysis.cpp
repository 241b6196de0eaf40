#include "planner/streamline_analysis.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "kernels/error.h"

namespace decant::planner {
namespace {

// Least-squares sums of points (τ_i, y_i), y_i = x_i − ½ g τ_i², τ_i = t_i − t_ref.
// Fitting x = ½ g τ² + v0 τ + c0 is fitting y by a line in τ. The residual does not
// depend on t_ref: shifting the time origin changes y by a linear function of τ, which the
// line absorbs. So t_ref is chosen only to keep the sums well conditioned.
struct Sums {
  double n = 0, st = 0, stt = 0;
  Eigen::Vector3d sy = Eigen::Vector3d::Zero(), sty = Eigen::Vector3d::Zero();
  double syy = 0;

  void add(double tau, const Eigen::Vector3d& y, double sign = 1.0) {
    n += sign;
    st += sign * tau;
    stt += sign * tau * tau;
    sy += sign * y;
    sty += sign * tau * y;
    syy += sign * y.squaredNorm();
  }
  // Residual sum of squares of the best fit; optionally the fit itself (at τ = 0).
  double sse(Eigen::Vector3d* v0 = nullptr, Eigen::Vector3d* c0 = nullptr) const {
    const double det = n * stt - st * st;
    if (n < 2 || !(det > 0)) return 0.0;
    const Eigen::Vector3d c = (stt * sy - st * sty) / det;
    const Eigen::Vector3d v = (n * sty - st * sy) / det;
    if (v0) *v0 = v;
    if (c0) *c0 = c;
    return std::max(0.0, syy - c.dot(sy) - v.dot(sty));
  }
  double rms() const { return n > 0 ? std::sqrt(sse() / n) : 0.0; }
  // Distance of point (τ, y) from the current fit.
  double residual(double tau, const Eigen::Vector3d& y) const {
    Eigen::Vector3d v0 = Eigen::Vector3d::Zero(), c0 = Eigen::Vector3d::Zero();
    sse(&v0, &c0);
    return (y - c0 - tau * v0).norm();
  }
};

// Growth accepts a point only if, after refitting with it, (a) the point lies within the
// growth threshold of the curve and (b) the whole segment's RMS error stays below ε.
bool try_grow(Sums& s, double tau, const Eigen::Vector3d& y, double threshold, double eps) {
  Sums c = s;
  c.add(tau, y);
  if (!(c.residual(tau, y) <= threshold) || !(c.rms() < eps)) return false;
  s = c;
  return true;
}

Eigen::Vector3d reduced(const Eigen::Vector3f& x, double tau, const Eigen::Vector3d& g) {
  return x.cast<double>() - 0.5 * tau * tau * g;
}

constexpr int kRebaseEvery = 64;  // steps between re-centring the window sums' time origin
// Growth threshold per point: 3x the best window's RMS error (its noise level: what
// "relative error" means here), at least 0.1 mm and at most ε. A point that leaves the
// curve by more than the noise ends S2, so the start of S2 is found to within a step even
// where the flight begins tangentially (a C1 hand-over from the container wall, whose
// deviation k steps back is only ½|g|(kΔt)²: 0.5 mm at k = 1, 2 mm at k = 2).
constexpr double kGrowthNoiseFactor = 3.0;
constexpr double kGrowthFloor = 1e-4;

}  // namespace

void StreamlineParams::validate() const {
  if (window < 3) fail("streamline window K must be >= 3 steps, got ", window);
  if (!(epsilon > 0) || !std::isfinite(epsilon)) fail("streamline epsilon must be > 0 m, got ", epsilon);
  if (!(dt > 0) || !std::isfinite(dt)) fail("streamline dt must be > 0 s, got ", dt);
  if (!gravity.allFinite() || gravity.norm() == 0) fail("streamline gravity must be finite and non-zero");
  const int h = history == 0 ? 4 * window : history;
  if (h < window + 1) fail("streamline history H must exceed K = ", window, ", got ", h);
  if (max_segment < window) fail("streamline max_segment must be >= K = ", window, ", got ", max_segment);
  if (batch < 1 || batch > 1024) fail("streamline batch must be 1..1024 frames, got ", batch);
  const double L = (window - 1) * dt;
  const double rest_rms = 0.0745 * 0.5 * gravity.norm() * L * L;
  if (rest_rms < 1.5 * epsilon)
    fail("streamline window K = ", window, " (", L, " s) is too short for epsilon = ", epsilon,
         " m: liquid at rest fits free fall with RMS ", rest_rms,
         " m; use K >= ", 1 + static_cast<int>(std::ceil(std::sqrt(1.5 * epsilon / (0.0745 * 0.5 * gravity.norm())) / dt)));
}

StreamlineAnalyser::StreamlineAnalyser(const StreamlineParams& params, std::size_t particles)
    : p_(params) {
  p_.validate();
  H_ = p_.history == 0 ? 4 * p_.window : p_.history;
  ring_slots_ = H_ + p_.batch - 1;
  ring_.assign(particles * static_cast<std::size_t>(ring_slots_), Eigen::Vector3f::Zero());
  pending_.reserve(static_cast<std::size_t>(p_.batch));
  window_sums_.assign(particles * 7, 0.0);
  segment_sums_.assign(particles * 10, 0.0);
  segment_ref_time_.assign(particles, 0.0);
  flights_.assign(particles, FreeFlight{});
  segments_.resize(particles);
  settled_flag_.assign(particles, 0);
  best_window_error_.assign(particles, std::numeric_limits<double>::infinity());
  grow_threshold_.assign(particles, 0.0);
}

void StreamlineAnalyser::add_frame(int step, std::span<const Eigen::Vector3f> positions,
                                   std::span<const std::int64_t> ids,
                                   const Eigen::Isometry3d& container_pose) {
  if (step != added_) fail("streamline analyser expected frame ", added_, ", got ", step);
  if (positions.size() != particles() || ids.size() != particles())
    fail("streamline analyser expected ", particles(), " particles in frame ", step, ", got ",
         positions.size(), " positions and ", ids.size(), " ids");
  poses_.push_back(container_pose);
  // Re-centre the window sums' time origin now and then (conditioning); recomputed below.
  if (step - last_rebase_ >= kRebaseEvery) {
    window_ref_time_ = step * p_.dt;
    last_rebase_ = step;
  }
  FrameInfo fi;
  fi.step = step;
  fi.ref_time = window_ref_time_;
  fi.last_rebase = last_rebase_;
  // n, Σt, Σt² of the trailing window depend only on the step, not on the particle: once
  // per frame (they were summed per particle, a K-term loop for each of 60k particles;
  // the same sums in the same order, so the same bits).
  for (int s = std::max(0, step - p_.window + 1); s <= step; ++s) {
    const double tau = s * p_.dt - window_ref_time_;
    fi.n += 1; fi.st += tau; fi.stt += tau * tau;
  }
  const std::size_t n = particles();
  Eigen::Vector3f* slot = &ring_[static_cast<std::size_t>(step % ring_slots_) * n];
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 4096),
                    [&](const tbb::blocked_range<std::size_t>& r) {
                      for (std::size_t k = r.begin(); k != r.end(); ++k) {
                        const auto id = ids[k];
                        if (id < 0 || static_cast<std::size_t>(id) >= n)
                          fail("streamline analyser: particle id ", id, " out of range [0, ", n,
                               ") in frame ", step);
                        slot[id] = positions[k];
                      }
                    });
  pending_.push_back(fi);
  ++added_;
  if (static_cast<int>(pending_.size()) >= p_.batch) flush();
}

void StreamlineAnalyser::flush() {
  if (pending_.empty()) return;
  const std::size_t n = particles();
  // Particle by particle, its pending frames in order (the state stays in cache).
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024),
                    [&](const tbb::blocked_range<std::size_t>& r) {
                      for (std::size_t id = r.begin(); id != r.end(); ++id)
                        for (const FrameInfo& fi : pending_) process_particle(id, fi);
                    });
  frames_ += static_cast<int>(pending_.size());
  pending_.clear();
}

void StreamlineAnalyser::process_particle(std::size_t id, const FrameInfo& fi) {
  const int i = fi.step;  // this frame's step
  const int K = p_.window;
  const Eigen::Vector3d& g = p_.gravity;
  const double window_ref_time = fi.ref_time;
  // The ring is slot-major (slot × particle): a frame writes one contiguous slot and reads
  // another, instead of two cache lines per particle (measured: bench/streamline_bench.cpp).
  const std::size_t n = flights_.size();
  auto at = [&](int step) -> const Eigen::Vector3f& {
    return ring_[static_cast<std::size_t>(step % ring_slots_) * n + id];
  };
  const Eigen::Vector3f x = at(i);

  // --- trailing K-window sums (sliding; recomputed from the ring when re-based) ---------
  double* w = &window_sums_[id * 7];
  Sums win;
  const int first = std::max(0, i - K + 1);
  if (i == fi.last_rebase || i < K) {
    // (Re)compute from the ring: cheap, every kRebaseEvery steps or while filling.
    for (int s = first; s <= i; ++s) win.add(s * p_.dt - window_ref_time, reduced(at(s), s * p_.dt - window_ref_time, g));
  } else {
    win.sy = Eigen::Vector3d(w[0], w[1], w[2]);
    win.sty = Eigen::Vector3d(w[3], w[4], w[5]);
    win.syy = w[6];
    const double tn = i * p_.dt - window_ref_time, to = (i - K) * p_.dt - window_ref_time;
    const Eigen::Vector3d yn = reduced(x, tn, g), yo = reduced(at(i - K), to, g);
    win.sy += yn - yo;
    win.sty += tn * yn - to * yo;
    win.syy += yn.squaredNorm() - yo.squaredNorm();
  }
  w[0] = win.sy.x(); w[1] = win.sy.y(); w[2] = win.sy.z();
  w[3] = win.sty.x(); w[4] = win.sty.y(); w[5] = win.sty.z();
  w[6] = win.syy;
  // n, st, stt of the window depend only on the steps, not on the particle (add_frame).
  win.n = fi.n; win.st = fi.st; win.stt = fi.stt;

  FreeFlight& f = flights_[id];
  Segment& seg = segments_[id];
  double* ss = &segment_sums_[id * 10];
  auto load = [&] {
    Sums s;
    s.n = ss[0]; s.st = ss[1]; s.stt = ss[2];
    s.sy = Eigen::Vector3d(ss[3], ss[4], ss[5]);
    s.sty = Eigen::Vector3d(ss[6], ss[7], ss[8]);
    s.syy = ss[9];
    return s;
  };
  auto store = [&](const Sums& s) {
    ss[0] = s.n; ss[1] = s.st; ss[2] = s.stt;
    ss[3] = s.sy.x(); ss[4] = s.sy.y(); ss[5] = s.sy.z();
    ss[6] = s.sty.x(); ss[7] = s.sty.y(); ss[8] = s.sty.z();
    ss[9] = s.syy;
  };
  const double tref = segment_ref_time_[id];

  // --- forward growth of the current segment by this frame's point -------------------
  if (f.valid && f.growing && f.end == i - 1) {
    Sums s = load();
    const double tau = i * p_.dt - tref;
    if (static_cast<int>(seg.points.size()) < p_.max_segment &&
        try_grow(s, tau, reduced(x, tau, g), grow_threshold_[id], p_.epsilon)) {
      store(s);
      seg.points.push_back(x);
      f.end = i;
      f.error = s.rms();
    } else {
      f.growing = false;
      settled_flag_[id] = 1;
    }
  }

  // --- a new least-error window? (eq. 4: the window of minimum error) ----------------
  if (i < K - 1) return;
  const double e = win.rms();
  if (!(e < best_window_error_[id])) return;
  best_window_error_[id] = e;
  const int ws = i - K + 1;
  // A better window restarts the segment even inside the current one: growth bounds
  // depend on the best window's error, and the paper grows from the least-error window.
  if (!(e < p_.epsilon)) {
    // Least error so far, but no free flight (f.valid is false here: a valid segment has
    // error < ε <= e). Remember where, for diagnostics.
    f.start = ws;
    f.end = i;
    f.error = e;
    return;
  }
  // Restart the segment from this window, then grow it backward through the history.
  segment_ref_time_[id] = ws * p_.dt;
  const double t0 = ws * p_.dt;
  Sums s;
  for (int k = ws; k <= i; ++k) s.add(k * p_.dt - t0, reduced(at(k), k * p_.dt - t0, g));
  grow_threshold_[id] = std::clamp(kGrowthNoiseFactor * e, kGrowthFloor, p_.epsilon);
  int start = ws;
  const int oldest = std::max(0, i - H_ + 1);
  while (start > oldest && i - start + 1 < p_.max_segment) {
    const double tau = (start - 1) * p_.dt - t0;
    if (!try_grow(s, tau, reduced(at(start - 1), tau, g), grow_threshold_[id], p_.epsilon)) break;
    --start;
  }
  store(s);
  seg.points.clear();
  for (int k = start; k <= i; ++k) seg.points.push_back(at(k));
  f.valid = true;
  f.start = start;
  f.end = i;
  f.error = s.rms();
  f.growing = true;
  settled_flag_[id] = 0;
}

std::size_t StreamlineAnalyser::valid_count() const {
  return static_cast<std::size_t>(
      std::count_if(flights_.begin(), flights_.end(), [](const FreeFlight& f) { return f.valid; }));
}

std::vector<Eigen::Vector3d> StreamlineAnalyser::curve_in_world(std::size_t id) const {
  std::vector<Eigen::Vector3d> out;
  if (!flights_.at(id).valid) return out;
  for (const auto& x : segments_[id].points) out.push_back(x.cast<double>());
  return out;
}

std::vector<Eigen::Vector3d> StreamlineAnalyser::curve_in_container(std::size_t id) const {
  std::vector<Eigen::Vector3d> out = curve_in_world(id);
  if (out.empty()) return out;
  const Eigen::Isometry3d inv = poses_.at(static_cast<std::size_t>(flights_[id].start)).inverse();
  for (auto& x : out) x = inv * x;
  return out;
}

std::vector<std::size_t> StreamlineAnalyser::take_settled() {
  std::vector<std::size_t> out;
  for (std::size_t id = 0; id < settled_flag_.size(); ++id)
    if (settled_flag_[id]) {
      out.push_back(id);
      settled_flag_[id] = 0;
    }
  return out;
}

std::size_t StreamlineAnalyser::memory_bytes() const {
  std::size_t b = ring_.capacity() * sizeof(Eigen::Vector3f) +
                  (window_sums_.capacity() + segment_sums_.capacity() +
                   segment_ref_time_.capacity() + best_window_error_.capacity() + grow_threshold_.capacity()) * sizeof(double) +
                  flights_.capacity() * sizeof(FreeFlight) + segments_.capacity() * sizeof(Segment) +
                  settled_flag_.capacity() + poses_.capacity() * sizeof(Eigen::Isometry3d);
  for (const auto& s : segments_) b += s.points.capacity() * sizeof(Eigen::Vector3f);
  return b;
}

double free_fall_fit_rms(std::span<const Eigen::Vector3d> x, std::span<const double> t,
                         const Eigen::Vector3d& g, Eigen::Vector3d* v0, Eigen::Vector3d* c0) {
  DECANT_CHECK(x.size() == t.size(), "free_fall_fit_rms: ", x.size(), " points but ", t.size(), " times");
  if (x.empty()) return 0.0;
  // Shift time and position origins to the first point: the residual is invariant (a
  // constant shift of y and a linear change from the time shift are absorbed by the fit)
  // and the sums stay small, which keeps the normal equations well conditioned.
  Sums s;
  const double t0 = t[0];
  const Eigen::Vector3d x0 = x[0];
  for (std::size_t k = 0; k < x.size(); ++k) {
    const double tau = t[k] - t0;
    s.add(tau, x[k] - x0 - 0.5 * tau * tau * g);
  }
  const double sse = s.sse(v0, c0);
  if (v0 || c0) {
    // Map the fit back to the caller's time origin: x = x0 + ½g(t−t0)² + v(t−t0) + c.
    const Eigen::Vector3d v = v0 ? *v0 : Eigen::Vector3d::Zero(), c = c0 ? *c0 : Eigen::Vector3d::Zero();
    if (v0) *v0 = v - g * t0;
    if (c0) *c0 = x0 + c - v * t0 + 0.5 * g * t0 * t0;
  }
  return s.n > 0 ? std::sqrt(sse / s.n) : 0.0;
}

}  // namespace decant::planner
