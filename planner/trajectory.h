// @file trajectory.h
// @brief Q_C: N joint configurations of a D-joint robot at a fixed interval (paper §3.1).
#pragma once

#include <Eigen/Core>

#include <string>
#include <vector>

namespace decant::planner {

// Row i is q_{i+1} at time t_i = i * dt (row 0 is q_1, fixed: Dirichlet condition).
struct Trajectory {
  Eigen::MatrixXd q;                     // N x D joint positions (rad or m)
  double dt = 0.01;                      // seconds between rows
  std::vector<std::string> joint_names;  // D names, in column order

  int steps() const { return static_cast<int>(q.rows()); }
  int dofs() const { return static_cast<int>(q.cols()); }
  double duration() const { return dt * (steps() > 0 ? steps() - 1 : 0); }
  double time(int i) const { return dt * i; }

  // N = round(T / dt) + 1 rows, every row equal to q1 (the pass-1 start of Algorithm 1).
  static Trajectory constant(const Eigen::VectorXd& q1, double T, double dt,
                             std::vector<std::string> joint_names);
  // Throws decant::Error naming the problem if sizes disagree or values are not finite.
  void validate() const;
};

}  // namespace decant::planner
