// @file guidance.h
// @brief c_guide* (paper §4.2, eq. 3): pull every particle's free-flight curve onto the
//        target opening centre, the curve held rigidly attached to the source container.
//
//   c_guide* = w · (1/n) Σ_j dist( T_Od(q_{s_j}) · P^j_S2 , c_Os0 )      (Mean, default)
//   c_guide* = w Σ_j dist( T_Od(q_{s_j}) · P^j_S2 , c_Os0 )              (Sum: the paper)
//
// s_j is the row at which particle j's free flight S2 starts (planner/streamline_analysis.h),
// P^j_S2 its S2 points in the container frame at that row, dist the distance from the
// target opening centre c_Os0 to the piecewise-linear curve, n the number of terms (the
// valid streamlines). As in the paper, the curve's dependence on the simulation is
// ignored: only its dependence on q_{s_j} through the container pose T_Od(q) is
// differentiated. By the envelope theorem the gradient of the distance to the closest
// point y (on segment (a, b) at fixed parameter) is −(c − y)ᵀ/‖c − y‖ · J_y, J_y the
// Jacobian of y as a point attached to the tip link. At distance 0 the term is at its
// minimum: gradient 0.
//
// Why the mean (a departure in scale only: the minimizer of c_guide* alone is the same).
// The paper sums over particles with weight 1 beside c_smooth, c_dir and c_orient. A sum
// grows with the particle count, so the same pour at 3,500 particles (the bundled scenes)
// and at 60,000 (the paper's benchmarks) gives the refinement two different objectives:
// c_guide* outweighed the other terms ~1000× at 3.5k (README, "The planning loop") and
// would 17× more at 60k, and a trust-region weight tuned at one resolution would not hold
// at the other. The mean is the average miss in metres, independent of the resolution;
// the scene's /planner/guide_weight sets its scale against the other terms.
//
// Evaluation (measured in bench/planner_bench.cpp, BM_GuidanceEnergy): each distance is
// computed in the container frame of its row (rigid motion keeps distances), so no curve
// point is transformed; the forces −(c − y)/‖c − y‖ of all terms of a row are summed as
// one wrench (F, Σ y × f) and mapped through the tip Jacobian once per row
// (TrajectoryKinematics::add_tip_wrench_t); the kinematics sweep that serves the other
// energies gives the poses, so c_guide* does no forward kinematics. Curves live in one
// flat float array with a bounding sphere per 8 segments, and a term searches only the
// chunks whose sphere is nearer than its best segment so far (the same minimum as
// visiting every segment); the per-row index is rebuilt only after terms change. Rows are processed in
// parallel, each row's terms in insertion order by one task, and rows summed in row
// order: the value does not depend on the thread count. Nothing is allocated per
// evaluation.
//
// Terms are added one particle at a time as the analysis settles them (add_term), so the
// energy is built while the rest of the liquid still flows (issue 7: overlap).
#pragma once

#include <Eigen/Core>

#include <mutex>
#include <vector>

#include "planner/energies/energy.h"

namespace decant::planner {

class GuidanceEnergy final : public Energy {
 public:
  enum class Scale { Mean, Sum };
  explicit GuidanceEnergy(double weight = 1.0, Scale scale = Scale::Mean)
      : Energy("guide"), weight_(weight), scale_(scale) {}

  // Adds particle `particle`'s term: S2 starts at trajectory row `row`, `curve` in the
  // container frame (>= 1 point). Replaces an earlier term of the same particle.
  // Thread-safe (the analyser's node may add while nobody evaluates).
  void add_term(std::size_t particle, int row, const std::vector<Eigen::Vector3d>& curve);
  void clear();
  std::size_t terms() const;
  Scale scale() const { return scale_; }
  double weight() const { return weight_; }

  double evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const override;

 private:
  struct Term {
    std::size_t particle;
    int row;
    std::size_t first, count;  // its points in points_
    std::size_t chunk;         // its first chunk in chunks_
  };
  // kChunk consecutive segments of a curve and a sphere that holds them: the distance to
  // the sphere bounds the distance to those segments from below, so a term visits only
  // the chunks that can hold its closest point (measured: BM_GuidanceEnergy).
  static constexpr std::size_t kChunk = 8;
  struct Chunk {
    Eigen::Vector3f centre;
    float radius;  // rounded up: the bound stays a bound
  };
  void index_rows() const;  // rows_, row_terms_ from terms_ (mutex held)
  // Distance from c to the curve of `term` and its closest point (container frame).
  double term_distance(const Term& term, const Eigen::Vector3d& c, Eigen::Vector3d* closest) const;

  double weight_;
  Scale scale_;
  mutable std::mutex mutex_;
  mutable std::vector<Term> terms_;  // insertion order; by row once indexed (see below)
  // Every curve, container frame, as floats (the analyser's own precision; half the memory
  // traffic of an evaluation); replaced terms leave garbage.
  mutable std::vector<Eigen::Vector3f> points_;
  mutable std::vector<Chunk> chunks_;
  mutable std::vector<std::size_t> index_;       // particle -> position in terms_ + 1 (0: none)
  // Built on the first evaluation after a change (index_rows, which also sorts terms_,
  // points_ and chunks_ by row): the distinct rows in increasing order, terms_
  // [row_begin_[r], row_begin_[r+1]) theirs in insertion order, and per-row scratch for
  // the partial value and the wrench.
  mutable bool indexed_ = false;
  mutable std::vector<int> rows_;
  mutable std::vector<std::size_t> row_begin_;
  mutable std::vector<double> row_value_;
  mutable std::vector<Eigen::Vector3d> row_force_, row_moment_;
  mutable Eigen::VectorXd row_grad_;  // D: one row's gradient (Q is column-major)
};

// Distance from c to the polyline `curve` (>= 1 point) and the closest point on it.
double distance_to_polyline(const std::vector<Eigen::Vector3d>& curve, const Eigen::Vector3d& c,
                            Eigen::Vector3d* closest = nullptr);

}  // namespace decant::planner
