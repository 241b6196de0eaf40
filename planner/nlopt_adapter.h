// @file nlopt_adapter.h
// @brief The one door to NLopt: Augmented Lagrangian (NLOPT_AUGLAG, Birgin & Martínez)
//        with NLOPT_LD_LBFGS as the sub-problem solver, as in the paper (§4).
//
// The adapter knows nothing about robots: it solves
//   min f(x)  s.t.  lower ≤ x ≤ upper,  c_f(x) ≤ tol_f  for every inequality family f
// where each family is one NLopt vector constraint (add_inequality_mconstraint) of m_f
// entries with a dense m_f × n gradient. planner/optimizer.h builds such a problem from
// the energies and maps the result back (Drake's problem / Solve / result split).
//
// Outer iterations are observable. NLopt does not report them, but its AUGLAG
// (src/algs/auglag/auglag.c, NLopt 2.7) calls the objective WITHOUT a gradient exactly
// once before the first sub-problem (to choose ρ, only when there are constraints) and
// once after each sub-problem, at the sub-problem's solution; L-BFGS always asks for the
// gradient. The adapter treats each gradient-free call as an outer-iteration boundary,
// evaluates the families there and mirrors AUGLAG's published update, so the record has
// the multipliers NLopt keeps to itself:
//   ρ₀ = max(1e-6, min(10, 2|f|/Σ max(c,0)²)),  μ ← min(max(0, μ + ρc), 1e20),
//   ICM = max |max(c, −μ_old/ρ)|,  ρ ← 10ρ if ICM > ½ ICM_prev.
// (A mirror, not a read-back: if NLopt's rule changes, the test
// NloptAdapter.MirroredMultiplierMatchesKkt fails.)
//
// @code
//   NlpProblem p;  p.n = 1;  p.lower = {-10};  p.upper = {10};
//   p.objective = [](const double* x, double* g) { if (g) g[0] = 2*(x[0]-2); return (x[0]-2)*(x[0]-2); };
//   p.inequalities.push_back({"x<=1", 1, 1e-8, [](const double* x, double* c, double* g) {
//       c[0] = x[0] - 1;  if (g) g[0] = 1; }});
//   NlpResult r = solve_auglag(p, {0.0}, {});   // r.x ≈ {1}, r.outer.back().multipliers ≈ {{2}}
// @endcode
#pragma once

#include <functional>
#include <string>
#include <vector>

namespace decant::planner {

struct NlpFamily {
  std::string name;
  int m = 0;               // entries
  double tolerance = 0.0;  // c ≤ tolerance counts as feasible (NLopt's per-entry tol)
  // c (m entries) at x; if grad is not null, ∂c/∂x row-major m × n.
  std::function<void(const double* x, double* c, double* grad)> evaluate;
};

struct NlpProblem {
  int n = 0;
  std::vector<double> lower, upper;  // n entries each (±inf allowed)
  // f(x); if grad is not null, ∂f/∂x (n entries). May throw decant::Error.
  std::function<double(const double* x, double* grad)> objective;
  std::vector<NlpFamily> inequalities;
};

struct NlpOptions {
  int max_evaluations = 3000;      // all objective calls (with or without gradient)
  double max_seconds = 120.0;
  int max_outer_iterations = 12;   // enforced by the adapter (see solve_auglag)
  double ftol_rel = 1e-5;          // between outer iterations (AUGLAG)
  double xtol_rel = 1e-5;
  double inner_ftol_rel = 1e-8;    // L-BFGS sub-problem
  int inner_max_evaluations = 400;
  int lbfgs_memory = 10;
};

// One outer iteration as seen at its boundary (see @file).
struct NlpOuterIteration {
  int index = 0;                 // 0: the starting point (ρ₀); k ≥ 1: after sub-problem k
  int evaluations = 0;           // objective calls so far
  double seconds = 0.0;          // since the solve started
  double objective = 0.0;        // f at this point
  std::vector<std::vector<double>> constraints;  // per family: c (m entries)
  std::vector<std::vector<double>> multipliers;  // per family: μ after this update
  double rho = 0.0;              // ρ after this update
  double icm = 0.0;              // NLopt's infeasibility-complementarity measure
  bool feasible = false;         // every c ≤ tolerance
};

struct NlpResult {
  std::vector<double> x;         // NLopt's answer (AUGLAG's best point)
  double objective = 0.0;
  int code = 0;                  // nlopt_result
  std::string status;            // e.g. "ftol_reached", "max_outer_iterations", "failure"
                                 // (L-BFGS's line search made no progress: x is still
                                 // AUGLAG's best point; judge it by its constraints)
  int evaluations = 0;           // objective calls
  int gradient_evaluations = 0;  // of which with gradient
  double seconds = 0.0;
  std::vector<NlpOuterIteration> outer;
};

// Called at every outer-iteration boundary with the point NLopt evaluated there.
using NlpObserver = std::function<void(const NlpOuterIteration&, const double* x)>;

// Runs AUGLAG + LD_LBFGS from x0 (clamped into the bounds). The outer-iteration limit
// is enforced by a forced stop at the first evaluation of the sub-problem after the
// limit, so the result is AUGLAG's best point up to and including the last completed
// outer iteration. An exception thrown by a callback stops NLopt and is rethrown here.
// NaN from a callback is an error naming the function.
NlpResult solve_auglag(const NlpProblem& problem, std::vector<double> x0,
                       const NlpOptions& options, const NlpObserver& observer = {});

}  // namespace decant::planner
