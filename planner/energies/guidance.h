// @file guidance.h
// @brief c_guide* (paper §4.2, eq. 3): pull every particle's free-flight curve onto the
//        target opening centre, the curve held rigidly attached to the source container.
//
//   c_guide* = w Σ_j dist( T_Od(q_{s_j}) · P^j_S2 , c_Os0 )
//
// s_j is the row at which particle j's free flight S2 starts (planner/streamline_analysis.h),
// P^j_S2 its S2 points in the container frame at that row, dist the distance from the
// target opening centre c_Os0 to the piecewise-linear curve. As in the paper, the curve's
// dependence on the simulation is ignored: only its dependence on q_{s_j} through the
// container pose T_Od(q) = world_T_tip(q) · tip_T_container is differentiated. By the
// envelope theorem the gradient of the distance to the closest point y (on segment
// (a, b) at fixed parameter) is −(c − y)ᵀ/‖c − y‖ · J_y, J_y the Jacobian of y as a point
// attached to the tip link. At distance 0 the term is at its minimum: gradient 0.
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
  explicit GuidanceEnergy(double weight = 1.0) : Energy("guide"), weight_(weight) {}

  // Adds particle `particle`'s term: S2 starts at trajectory row `row`, `curve` in the
  // container frame (>= 1 point). Replaces an earlier term of the same particle.
  // Thread-safe (the analyser's node may add while nobody evaluates).
  void add_term(std::size_t particle, int row, std::vector<Eigen::Vector3d> curve);
  void clear();
  std::size_t terms() const;

  double evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const override;

 private:
  struct Term {
    std::size_t particle;
    int row;
    std::vector<Eigen::Vector3d> curve;  // container frame
  };
  double weight_;
  mutable std::mutex mutex_;
  std::vector<Term> terms_;
  std::vector<std::size_t> index_;  // particle -> position in terms_ + 1 (0: none)
};

// Distance from c to the polyline `curve` (>= 1 point) and the closest point on it.
double distance_to_polyline(const std::vector<Eigen::Vector3d>& curve, const Eigen::Vector3d& c,
                            Eigen::Vector3d* closest = nullptr);

}  // namespace decant::planner
