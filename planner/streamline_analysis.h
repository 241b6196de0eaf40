// @file streamline_analysis.h
// @brief Finding each particle's free-flight stage S2 (paper §4.2, eq. 4), frame by frame.
//
// A particle's streamline P^j = {x^j_i} has three stages: S1 inside the source container,
// S2 free flight, S3 inside the target. In S2 gravity dominates, so the streamline is close
// to x(t) = ½ g t² + v0 t + c0. Eq. (4) fits that curve (g known; v0, c0 free) by least
// squares over every window W of K consecutive steps, takes the window of least error, and
// grows it one step at a time while the error stays below ε. The first step of the grown
// window starts S2. Here a window's error is the RMS distance of its points from the fit
// (m); a window is a free flight if that is below ε (the particle radius). Growth takes a
// neighbouring step if, refitted, the segment's RMS stays below ε and the new point lies
// within 3x the best window's RMS (its noise level) of the curve: the paper's "relative
// error" bound, which finds the start of S2 within a step (see the .cpp for why).
//
// Streaming, so that the pass is never stored whole (60k particles x 1500 steps would be
// 1 GB of floats): per particle the analyser keeps a ring buffer of the last H positions,
// O(1) sliding least-squares sums of the trailing K-window, and the best segment found so
// far (its points only). When a trailing window beats the best error, the segment restarts
// from it and grows backward greedily through the ring buffer at once, then forward as
// frames arrive. Deviation from the paper, stated: backward growth is bounded by H − K
// steps of history (default H = 4K), and forward/backward growth are not interleaved.
//
// Choosing K: a particle at rest (or moving at constant velocity) inside a container fits
// the free-fall curve with RMS error 0.0745·½|g|·L² for a window of duration L = (K−1)Δt
// (the residual of t² after a linear fit). That must exceed ε, or resting liquid passes as
// "free flight": StreamlineParams::validate refuses K with 0.0745·½|g|·L² < 1.5 ε.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace decant::planner {

struct StreamlineParams {
  int window = 21;                     // K: steps per sliding window
  double epsilon = 0.0075;             // ε (m): RMS error bound, default the particle radius
  double dt = 0.01;                    // s between frames
  Eigen::Vector3d gravity{0.0, 0.0, -9.81};
  int history = 0;                     // H: ring-buffer length; 0 means 4K
  int max_segment = 1024;              // cap on S2 length (steps); growth stops there
  // Frames analysed together, particle by particle (1: each frame as it comes). With B > 1
  // add_frame only stores the positions and every B-th frame runs the B frames for each
  // particle in turn, so its state (window sums, flight, best error: ~100 B) is read and
  // written once per B frames instead of once per frame — the analysis's memory traffic
  // shared the caches with the engine beside it. Same per-particle order of operations:
  // the same flights bit for bit; queries see the frames up to the last flush().
  int batch = 1;
  void validate() const;               // throws decant::Error naming the bad field
};

// One particle's S2, as found.
struct FreeFlight {
  bool valid = false;       // a window with error < ε was found
  int start = -1;           // first step of S2 (0-based frame index)
  int end = -1;             // last step of S2 (inclusive)
  double error = 0.0;       // RMS error (m) of the grown segment's fit
  bool growing = false;     // still extending forward (the pour of this particle goes on)
};

class StreamlineAnalyser {
 public:
  StreamlineAnalyser(const StreamlineParams& params, std::size_t particles);

  // Frame of step `step` (0, 1, 2, … in order, no gaps): particle ids[k] is at
  // positions[k]. Every id in [0, particles) must appear exactly once. `container_pose`
  // (world <- source container) is remembered so that S2 curves can be expressed in the
  // container's frame at the first step of S2. Parallel over particles; deterministic.
  void add_frame(int step, std::span<const Eigen::Vector3f> positions,
                 std::span<const std::int64_t> ids, const Eigen::Isometry3d& container_pose);

  // Analyses the frames stored since the last batch (batch > 1); a no-op otherwise. Call
  // before the queries below once the last frame is in.
  void flush();

  std::size_t particles() const { return flights_.size(); }
  int frames() const { return frames_; }  // frames analysed (added: frames() + pending)
  const FreeFlight& flight(std::size_t id) const { return flights_[id]; }
  std::size_t valid_count() const;

  // The S2 points of particle `id` in the source container's frame at step flight.start
  // (paper §4.2: "P^j_S2 is held rigidly attached to the container"). Empty if not valid.
  std::vector<Eigen::Vector3d> curve_in_container(std::size_t id) const;
  // Same points in world coordinates, as simulated.
  std::vector<Eigen::Vector3d> curve_in_world(std::size_t id) const;
  const Eigen::Isometry3d& container_pose(int step) const { return poses_[step]; }

  // Ids of particles whose S2 stopped growing since the last call (their energy term can
  // be built now, while the rest still flow).
  std::vector<std::size_t> take_settled();

  // Bytes held (ring buffers, segments, poses): what the analysis costs per pass.
  std::size_t memory_bytes() const;

 private:
  struct Segment {
    std::vector<Eigen::Vector3f> points;  // world positions, steps [start, start+size)
  };
  struct FrameInfo {  // what a frame's analysis needs besides the particle's own state
    int step = 0;
    double ref_time = 0;  // the window sums' time origin at this frame
    int last_rebase = 0;  // the step it was set at
    double n = 0, st = 0, stt = 0;  // n, Σt, Σt² of the trailing window (every particle's)
  };
  void process_particle(std::size_t id, const FrameInfo& fi);

  StreamlineParams p_;
  int H_ = 0;
  int ring_slots_ = 0;                     // H + batch − 1: a batch never overwrites history
  int frames_ = 0;
  int added_ = 0;                          // frames stored (frames_ + pending_.size())
  std::vector<FrameInfo> pending_;
  std::vector<Eigen::Vector3f> ring_;      // H x particles (slot-major), slot = step % H
  std::vector<double> window_sums_;        // per particle: Sy(3), Sty(3), Syy -> 7 doubles
  std::vector<double> segment_sums_;       // per particle: n, St, Stt, Sy(3), Sty(3), Syy -> 10
  std::vector<double> segment_ref_time_;   // per particle: the time origin of segment sums
  std::vector<double> best_window_error_;  // per particle: least K-window RMS so far
  std::vector<double> grow_threshold_;     // per particle: per-point growth bound (m)
  std::vector<FreeFlight> flights_;
  std::vector<Segment> segments_;
  std::vector<std::uint8_t> settled_flag_; // 1: settled, not yet taken
  std::vector<Eigen::Isometry3d, Eigen::aligned_allocator<Eigen::Isometry3d>> poses_;
  double window_ref_time_ = 0.0;           // time origin of every particle's window sums
  int last_rebase_ = 0;
};

// Least-squares fit of x(t) = ½ g t² + v0 t + c0 to points at times t_i (eq. 4): returns
// the RMS distance of the points from the fit. Exposed for tests and for reference.
double free_fall_fit_rms(std::span<const Eigen::Vector3d> x, std::span<const double> t,
                         const Eigen::Vector3d& g, Eigen::Vector3d* v0 = nullptr,
                         Eigen::Vector3d* c0 = nullptr);

}  // namespace decant::planner
