// @file constraints.h
// @brief Hard requirements of a trajectory as inequality-constraint families for the
//        Augmented Lagrangian: joint velocity limits, joint position limits, clearance
//        from static obstacles and between spheres (self).
//
// Each family has many individual constraints g_k(Q) ≤ 0, one per (row, joint) or
// (row, sphere) or (row, pair), over rows 1..N-1 (row 0 is q_1: fixed, checked but not
// optimized). NLopt's vector constraints take a dense m × n Jacobian, so one NLopt
// constraint per individual g_k (≈ 10^4 of them for N = 1501) would need a 10^4 × 10^4
// dense matrix per evaluation. Instead a family is handed to NLopt as `blocks` aggregated
// constraints, block b covering consecutive rows:
//
//   c_b(Q) = Σ_{k in rows of b} huber(ĝ_k),  ĝ_k = g_k / unit + β   (tightened by β),
//   huber(g) = 0 (g ≤ 0), g²/(2β) (0 < g < β), g − β/2 (g ≥ β)          (C¹),
//
// and c_b ≤ tol with tol = β/4. Since huber(ĝ_k) ≤ c_b ≤ β/4 < huber(β) = β/2, an
// NLopt-feasible block has ĝ_k < β, i.e. g_k < 0 for every individual constraint: NLopt's
// feasibility implies the true limits hold. Violations are reported individually
// (worst()) in the family's physical unit with the row and the joint/sphere.
#pragma once

#include <Eigen/Core>

#include <limits>
#include <string>
#include <vector>

#include "planner/energies/trajectory_kinematics.h"

namespace decant::planner {

// The worst individual constraint of a family: amount > 0 means violated by that much.
struct Violation {
  double amount = -std::numeric_limits<double>::infinity();  // in the family's unit
  int step = -1;                                              // row index
  std::string where;                                          // joint / sphere / pair
};

class ConstraintFamily {
 public:
  ConstraintFamily(std::string name, std::string unit, double unit_scale, double buffer);
  virtual ~ConstraintFamily() = default;
  ConstraintFamily(const ConstraintFamily&) = delete;
  ConstraintFamily& operator=(const ConstraintFamily&) = delete;

  const std::string& name() const { return name_; }
  const std::string& unit() const { return unit_; }
  double tolerance() const { return 0.25 * buffer_; }  // NLopt tol of every block

  // c_b for b < blocks (rows 1..N-1 split evenly). If grad is not null it holds `blocks`
  // matrices N × D, overwritten with ∂c_b/∂Q. Parallel over rows, deterministic.
  void aggregate(const TrajectoryKinematics& kin, int blocks, double* c,
                 std::vector<Eigen::MatrixXd>* grad) const;
  // The worst individual constraint on rows first..last (last < 0: N-1), true (not
  // tightened) limits.
  Violation worst(const TrajectoryKinematics& kin, int first = 0, int last = -1) const;

  // Block of row i (1 ≤ i ≤ N-1) when rows 1..N-1 are split into `blocks` blocks.
  static int block_of(int i, int n, int blocks) {
    return static_cast<int>((static_cast<long>(i - 1) * blocks) / (n - 1));
  }

 protected:
  // The individual constraints of a row: count() per row, value() of constraint j at
  // row i in the family unit (> 0: violated; −inf: absent, e.g. an infinite limit),
  // scale() of constraint j (value/scale is what is tightened by β), gradient() adds
  // ∂value/∂q_i into own (D) and ∂value/∂q_{i−1} into prev (D).
  virtual int count(const TrajectoryKinematics& kin) const = 0;
  virtual double value(const TrajectoryKinematics& kin, int i, int j) const = 0;
  virtual double scale(const TrajectoryKinematics&, int) const { return unit_scale_; }
  virtual void gradient(const TrajectoryKinematics& kin, int i, int j, double* own,
                        double* prev) const = 0;
  virtual std::string describe(const TrajectoryKinematics& kin, int j) const = 0;
  // value() of every constraint of row i into out (count() entries). The default calls
  // value(); families with many constraints per row override it with one tight loop (the
  // self pairs: ~10^5 virtual calls per evaluation otherwise).
  virtual void row_values(const TrajectoryKinematics& kin, int i, double* out) const;

 private:
  std::string name_, unit_;
  double unit_scale_, buffer_;
  mutable std::vector<double> scales_;  // scale(j), refreshed by aggregate()
  // Scratch per row: Σ huber and its gradients (own, prev), sized on first use.
  mutable std::vector<double> value_;
  mutable Eigen::MatrixXd own_, prev_;  // D x N (a row's gradient is a contiguous column)
};


// |q̇_{i,d}| = |q_{i,d} − q_{i−1,d}|/Δt ≤ v_max,d. Unit rad/s (m/s), scaled by v_max,d, β = 0.02
// (the optimizer keeps 1.4–2% below the limit).
class VelocityLimits final : public ConstraintFamily {
 public:
  VelocityLimits();
 protected:
  int count(const TrajectoryKinematics& kin) const override;
  double value(const TrajectoryKinematics& kin, int i, int j) const override;
  void gradient(const TrajectoryKinematics& kin, int i, int j, double* own, double* prev) const override;
  std::string describe(const TrajectoryKinematics& kin, int j) const override;
  double scale(const TrajectoryKinematics& kin, int j) const override;
};

// lower_d ≤ q_{i,d} ≤ upper_d (rad or m), β = 0.01.
class PositionLimits final : public ConstraintFamily {
 public:
  PositionLimits();
 protected:
  int count(const TrajectoryKinematics& kin) const override;
  double value(const TrajectoryKinematics& kin, int i, int j) const override;
  void gradient(const TrajectoryKinematics& kin, int i, int j, double* own, double* prev) const override;
  std::string describe(const TrajectoryKinematics& kin, int j) const override;
};

// d(x_ik) ≥ r_k + ε for every sphere that the chain moves (static obstacles), unit m,
// scaled by 1 cm, β = 1 mm.
class ObstacleClearance final : public ConstraintFamily {
 public:
  ObstacleClearance();
 protected:
  void row_values(const TrajectoryKinematics& kin, int i, double* out) const override;
  int count(const TrajectoryKinematics& kin) const override;
  double value(const TrajectoryKinematics& kin, int i, int j) const override;
  void gradient(const TrajectoryKinematics& kin, int i, int j, double* own, double* prev) const override;
  std::string describe(const TrajectoryKinematics& kin, int j) const override;
};

// ‖x_ia − x_ib‖ ≥ r_a + r_b + ε for every self pair, unit m, scaled by 1 cm, β = 1 mm.
class SelfClearance final : public ConstraintFamily {
 public:
  SelfClearance();
 protected:
  void row_values(const TrajectoryKinematics& kin, int i, double* out) const override;
  int count(const TrajectoryKinematics& kin) const override;
  double value(const TrajectoryKinematics& kin, int i, int j) const override;
  void gradient(const TrajectoryKinematics& kin, int i, int j, double* own, double* prev) const override;
  std::string describe(const TrajectoryKinematics& kin, int j) const override;
};

}  // namespace decant::planner
