// @file optimizer.h
// @brief Trajectory optimization: energies and constraint families build the problem,
//        solve_auglag (nlopt_adapter.h) solves it, the result is mapped back to a
//        Trajectory with a SolveRecord (Drake's KinematicTrajectoryOptimization split).
//
// Variables. By default (Parameterization::Increments) NLopt's variables are the per-step
// increments Δq_i = q_i − q_{i−1} of rows 1..N-1, so q_1 is fixed by construction and
// c_smooth = ½‖Δq‖² has the identity as Hessian. With the joint positions themselves as
// variables (Parameterization::Positions) c_smooth's Hessian is a chain Laplacian: every
// gradient step moves information one row, so a hint at row P = 600 needs ≥ 600 L-BFGS
// iterations to shape rows 1..P (Krylov argument), far beyond the 2 s budget. With
// increments, velocity limits |Δq| ≤ v_max·Δt are exact bounds and position limits become
// an inequality family; with positions it is the other way round. Both are supported;
// both kinds of limit are checked and reported either way.
//
// Decision (issue 6 asks for position limits as bounds and velocity limits as inequality
// constraints): increments stay the default. The point is that neither limit may
// be a mere penalty, and both are hard here: velocity limits hold at every iterate (bounds)
// and position limits are an inequality family whose NLopt feasibility implies the true
// limits (constraints.h), checked per row on the result. Box bounds exist in only one of
// the two coordinate systems, and the positions' chain-Laplacian conditioning is what
// breaks the time budget: on the bundled scene the positions run ended 0.37 m from the
// hint target after 913 evaluations (out of reach, no pass 2) where increments reach it
// to 5 mm in 305 (bench/planner_bench.cpp, BM_InitializationBundled/2 vs /0).
// `decant plan --parameterization positions` keeps the literal form available.
//
// Hard requirements (NLopt inequality families, constraints.h): velocity or position
// limits (whichever is not a bound), clearance from static obstacles, clearance between
// spheres. Soft terms (energies): whatever was added (add_energy), e.g. the initial
// c_obs + c_smooth + c_fluid of initialization.h.
//
// @code
//   TrajectoryOptimizer opt(problem);
//   add_initialization_energies(opt, problem, 1e3);
//   SolveOutcome out = opt.solve(Trajectory::constant(problem.q1, problem.duration, problem.dt,
//                                                     problem.robot.dof_names()), "pass1");
//   if (!out.record.feasible) std::cerr << out.record.infeasible;
// @endcode
#pragma once

#include <Eigen/Core>

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "planner/energies/constraints.h"
#include "planner/energies/energy.h"
#include "planner/energies/trajectory_kinematics.h"
#include "planner/problem.h"
#include "planner/trajectory.h"

namespace decant::planner {

struct TermValue {
  std::string name;
  double value = 0.0;
};

// The worst individual constraint of a family (amount > 0: violated) and how it is held.
struct FamilyReport {
  std::string name;         // velocity, position, clearance_static, clearance_self
  std::string unit;
  std::string enforced_as;  // "bounds" or "constraint"
  Violation worst;
};

struct IterationRecord {
  int outer = 0;            // 0: the start, k: after AUGLAG sub-problem k
  int evaluations = 0;
  double seconds = 0.0;
  double objective = 0.0;   // Σ terms (the objective NLopt minimizes)
  std::vector<TermValue> terms;
  std::vector<FamilyReport> families;
  // Per NLopt constraint family (velocity|position, clearance_static, clearance_self):
  // aggregated block values and mirrored multipliers μ (nlopt_adapter.h).
  std::vector<std::string> constraint_names;
  std::vector<std::vector<double>> constraint_values;
  std::vector<std::vector<double>> multipliers;
  double rho = 0.0;
  bool nlopt_feasible = false;
};

struct SolveRecord {
  std::string pass;
  std::string parameterization;  // "increments" or "positions"
  std::string status;            // NLopt's ending (nlopt_adapter.h)
  bool feasible = false;         // every family's worst ≤ 0 on every row (row 0 included)
  std::string infeasible;        // when not feasible: which constraint, where, at which step
  int variables = 0;
  int evaluations = 0;
  int gradient_evaluations = 0;
  double seconds = 0.0;
  double seconds_per_evaluation = 0.0;
  double objective = 0.0;
  std::vector<TermValue> terms;        // at the result
  std::vector<FamilyReport> families;  // at the result
  std::vector<IterationRecord> iterations;
};

struct SolveOutcome {
  Trajectory trajectory;
  SolveRecord record;
};

class TrajectoryOptimizer {
 public:
  // Validates `problem` and keeps a reference to it (it must outlive the optimizer).
  explicit TrajectoryOptimizer(const PouringProblem& problem);

  void add_energy(std::unique_ptr<Energy> energy);
  // Energies by name (nullptr if absent), e.g. to change HintEnergy's weight between passes.
  Energy* energy(const std::string& name);
  const std::vector<std::unique_ptr<Energy>>& energies() const { return energies_; }

  // Σ energies at q (N x D); per-term values into `terms` and ∂/∂Q into grad if given.
  double evaluate(const Eigen::MatrixXd& q, Eigen::MatrixXd* grad = nullptr,
                  std::vector<TermValue>* terms = nullptr);
  // The worst individual constraint of every family on rows first..last (last < 0: N-1).
  std::vector<FamilyReport> check(const Eigen::MatrixXd& q, int first = 0, int last = -1);

  // Minimizes from `start` (N x D, row 0 must equal problem.q1). Throws decant::Error only
  // for bad input or a failing callback; an infeasible result is reported in the record.
  // If q_1 itself violates a limit or clearance nothing is solved: status "start_infeasible".
  SolveOutcome solve(const Trajectory& start, const std::string& pass);

  // Polled before every objective evaluation of solve(); when it returns true, solve throws
  // decant::Cancelled naming the pass and the evaluations done (SIGINT, the C API's cancel
  // flag: a planning run stops within one evaluation, ~3-4 ms, not after the whole solve).
  void set_cancel(std::function<bool()> cancelled) { cancelled_ = std::move(cancelled); }

  const PouringProblem& problem() const { return problem_; }
  TrajectoryKinematics& kinematics() { return kin_; }

  // x <-> Q for the problem's parameterization (exposed for tests).
  void to_trajectory(const double* x, Eigen::MatrixXd& q) const;
  void to_variables(const Eigen::MatrixXd& q, double* x) const;
  // ∂/∂x from ∂/∂Q (row 0 dropped).
  void gradient_to_variables(const Eigen::MatrixXd& gq, double* gx) const;

 private:
  bool velocity_is_bound() const;
  const PouringProblem& problem_;
  TrajectoryKinematics kin_;
  std::vector<std::unique_ptr<Energy>> energies_;
  VelocityLimits velocity_;
  PositionLimits position_;
  ObstacleClearance clearance_static_;
  SelfClearance clearance_self_;
  Eigen::MatrixXd q_, g_;  // scratch N x D
  std::function<bool()> cancelled_;
};

// A family report's worst as one sentence, e.g. "velocity: joint 'iiwa_joint_2' exceeds
// its limit by 0.12 rad/s at step 512 (t = 5.12 s)".
std::string describe(const FamilyReport& f, double dt);

}  // namespace decant::planner
