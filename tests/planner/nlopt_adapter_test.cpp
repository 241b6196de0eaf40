// The NLopt adapter on problems with known optima and known KKT multipliers.
#include "planner/nlopt_adapter.h"

#include <gtest/gtest.h>

#include <cmath>

#include "kernels/error.h"

namespace decant::planner {
namespace {

// min (x0−2)² + (x1−1)²  s.t.  x0 + x1 ≤ 1   →   x* = (1, 0), λ* = 2 (∇f = −λ∇c at x*).
NlpProblem constrained_quadratic() {
  NlpProblem p;
  p.n = 2;
  p.lower = {-10, -10};
  p.upper = {10, 10};
  p.objective = [](const double* x, double* g) {
    if (g) g[0] = 2 * (x[0] - 2), g[1] = 2 * (x[1] - 1);
    return (x[0] - 2) * (x[0] - 2) + (x[1] - 1) * (x[1] - 1);
  };
  p.inequalities.push_back({"sum", 1, 1e-9, [](const double* x, double* c, double* g) {
                              c[0] = x[0] + x[1] - 1;
                              if (g) g[0] = 1, g[1] = 1;
                            }});
  return p;
}

TEST(NloptAdapter, ConstrainedQuadraticKnownOptimum) {
  NlpOptions o;
  o.ftol_rel = 1e-12;
  o.xtol_rel = 1e-10;
  o.max_outer_iterations = 30;
  const NlpResult r = solve_auglag(constrained_quadratic(), {0.0, 0.0}, o);
  EXPECT_NEAR(r.x[0], 1.0, 1e-5);
  EXPECT_NEAR(r.x[1], 0.0, 1e-5);
  EXPECT_NEAR(r.objective, 2.0, 1e-4);
  ASSERT_GE(r.outer.size(), 2u);
  EXPECT_EQ(r.outer.front().index, 0);  // the start, where AUGLAG picks ρ
  EXPECT_TRUE(r.outer.back().feasible);
  EXPECT_GT(r.evaluations, r.gradient_evaluations);
}

TEST(NloptAdapter, MirroredMultiplierMatchesKkt) {
  NlpOptions o;
  o.ftol_rel = 1e-14;
  o.xtol_rel = 1e-12;
  o.max_outer_iterations = 40;
  const NlpResult r = solve_auglag(constrained_quadratic(), {0.0, 0.0}, o);
  ASSERT_FALSE(r.outer.empty());
  EXPECT_NEAR(r.outer.back().multipliers.at(0).at(0), 2.0, 1e-3) << "the mirror of AUGLAG's μ "
                                                                      "update no longer matches";
  for (std::size_t k = 1; k < r.outer.size(); ++k) {
    EXPECT_EQ(r.outer[k].index, static_cast<int>(k));
    EXPECT_GE(r.outer[k].evaluations, r.outer[k - 1].evaluations);
    EXPECT_GE(r.outer[k].seconds, r.outer[k - 1].seconds);
  }
}

TEST(NloptAdapter, BoundsAreHonoured) {
  NlpProblem p;
  p.n = 3;
  p.lower = {-1, -1, -1};
  p.upper = {1, 0.5, 1};
  // min Σ (x_i − 3)²: the optimum is on the upper bounds.
  p.objective = [](const double* x, double* g) {
    double f = 0;
    for (int i = 0; i < 3; ++i) {
      f += (x[i] - 3) * (x[i] - 3);
      if (g) g[i] = 2 * (x[i] - 3);
    }
    return f;
  };
  const NlpResult r = solve_auglag(p, {5.0, 0.0, 0.0}, {});  // start clamped into bounds
  EXPECT_NEAR(r.x[0], 1.0, 1e-9);
  EXPECT_NEAR(r.x[1], 0.5, 1e-9);
  EXPECT_NEAR(r.x[2], 1.0, 1e-9);
}

TEST(NloptAdapter, VectorConstraintMultipliers) {
  // min ‖x‖² s.t. 1 − x_i ≤ 0 (i < 5): x* = 1, λ*_i = 2.
  NlpProblem p;
  p.n = 5;
  p.lower.assign(5, -5);
  p.upper.assign(5, 5);
  p.objective = [](const double* x, double* g) {
    double f = 0;
    for (int i = 0; i < 5; ++i) {
      f += x[i] * x[i];
      if (g) g[i] = 2 * x[i];
    }
    return f;
  };
  p.inequalities.push_back({"ge1", 5, 1e-9, [](const double* x, double* c, double* g) {
                              for (int i = 0; i < 5; ++i) {
                                c[i] = 1 - x[i];
                                if (g)
                                  for (int j = 0; j < 5; ++j) g[i * 5 + j] = i == j ? -1.0 : 0.0;
                              }
                            }});
  NlpOptions o;
  o.ftol_rel = 1e-14;
  o.xtol_rel = 1e-12;
  o.max_outer_iterations = 40;
  const NlpResult r = solve_auglag(p, std::vector<double>(5, 0.0), o);
  for (int i = 0; i < 5; ++i) {
    EXPECT_NEAR(r.x[i], 1.0, 1e-5);
    EXPECT_NEAR(r.outer.back().multipliers[0][i], 2.0, 1e-3);
  }
}

TEST(NloptAdapter, InfeasibleProblemIsReported) {
  // x ≤ −1 and x ≥ 1 cannot both hold.
  NlpProblem p;
  p.n = 1;
  p.lower = {-10};
  p.upper = {10};
  p.objective = [](const double* x, double* g) {
    if (g) g[0] = 2 * x[0];
    return x[0] * x[0];
  };
  p.inequalities.push_back({"both", 2, 1e-6, [](const double* x, double* c, double* g) {
                              c[0] = x[0] + 1;
                              c[1] = 1 - x[0];
                              if (g) g[0] = 1, g[1] = -1;
                            }});
  NlpOptions o;
  o.max_outer_iterations = 8;
  const NlpResult r = solve_auglag(p, {0.3}, o);
  ASSERT_FALSE(r.outer.empty());
  EXPECT_FALSE(r.outer.back().feasible);
  EXPECT_EQ(r.status, "max_outer_iterations");
  EXPECT_EQ(r.outer.back().index, 8);
}

TEST(NloptAdapter, NanObjectiveIsAnError) {
  NlpProblem p;
  p.n = 1;
  p.lower = {-1};
  p.upper = {1};
  p.objective = [](const double*, double* g) {
    if (g) g[0] = 0;
    return std::nan("");
  };
  try {
    solve_auglag(p, {0.0}, {});
    FAIL() << "NaN accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("objective"), std::string::npos) << e.what();
  }
}

TEST(NloptAdapter, CallbackExceptionIsRethrown) {
  NlpProblem p = constrained_quadratic();
  int calls = 0;
  p.objective = [&calls](const double* x, double* g) -> double {
    if (++calls == 5) fail("energy exploded at call 5");
    if (g) g[0] = 2 * x[0], g[1] = 2 * x[1];
    return x[0] * x[0] + x[1] * x[1];
  };
  EXPECT_THROW(
      {
        try {
          solve_auglag(p, {0.5, 0.5}, {});
        } catch (const Error& e) {
          EXPECT_NE(std::string(e.what()).find("exploded"), std::string::npos);
          throw;
        }
      },
      Error);
}

TEST(NloptAdapter, BadInputNamesTheProblem) {
  NlpProblem p = constrained_quadratic();
  EXPECT_THROW(solve_auglag(p, {0.0}, {}), Error);  // wrong start size
  p.lower = {1, 1};
  p.upper = {0, 0};
  EXPECT_THROW(solve_auglag(p, {0.0, 0.0}, {}), Error);
}

}  // namespace
}  // namespace decant::planner
