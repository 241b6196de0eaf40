// The acceptance rule of the planning loop (planner/acceptance.h) on hand-made outcome
// sequences: exact decisions and trust weights, no simulation.
#include "planner/acceptance.h"

#include <gtest/gtest.h>

using namespace decant::planner;

namespace {

Trajectory row(double v) {  // a one-row, one-joint trajectory that tells the steps apart
  Trajectory t;
  t.q = Eigen::MatrixXd::Constant(1, 1, v);
  return t;
}

}  // namespace

// τ = 0 is the strict rule: one particle fewer (of 1,458) is rejected, and the trust
// schedule is halve on acceptance (never below the scene's), ×4 on rejection.
TEST(Acceptance, ZeroToleranceIsTheStrictRule) {
  const AcceptanceRule rule{100.0, 0.0};
  AcceptedIterate acc = accept_initialization(rule, row(2), 1000.0 / 1458);
  EXPECT_EQ(acc.k, 2);
  EXPECT_DOUBLE_EQ(acc.trust, 100.0);
  EXPECT_FALSE(accept_step(rule, acc, 3, row(3), 999.0 / 1458));
  EXPECT_EQ(acc.k, 2);
  EXPECT_DOUBLE_EQ(acc.q.q(0, 0), 2.0);
  EXPECT_DOUBLE_EQ(acc.trust, 400.0);
  EXPECT_TRUE(accept_step(rule, acc, 4, row(4), 1000.0 / 1458));  // equal is accepted
  EXPECT_EQ(acc.k, 4);
  EXPECT_DOUBLE_EQ(acc.q.q(0, 0), 4.0);
  EXPECT_DOUBLE_EQ(acc.trust, 200.0);
  EXPECT_TRUE(accept_step(rule, acc, 5, row(5), 1100.0 / 1458));
  EXPECT_TRUE(accept_step(rule, acc, 6, row(6), 1200.0 / 1458));
  EXPECT_DOUBLE_EQ(acc.trust, 100.0);  // 200 → 100 → max(100, 50)
}

// A loss within τ is accepted and keeps the trust weight; a loss beyond it is rejected.
TEST(Acceptance, ToleranceAcceptsSmallLossesAndKeepsTheTrust) {
  const AcceptanceRule rule{100.0, 0.005};
  AcceptedIterate acc = accept_initialization(rule, row(2), 0.974);
  EXPECT_DOUBLE_EQ(acceptance_bar(rule, acc), 0.974 - 0.005);
  EXPECT_TRUE(accept_step(rule, acc, 3, row(3), 0.973));
  EXPECT_EQ(acc.k, 3);
  EXPECT_DOUBLE_EQ(acc.in_target, 0.973);
  EXPECT_DOUBLE_EQ(acc.best, 0.974);
  EXPECT_DOUBLE_EQ(acc.trust, 100.0);
  EXPECT_FALSE(accept_step(rule, acc, 4, row(4), 0.968));  // 0.974 − 0.968 > τ
  EXPECT_EQ(acc.k, 3);
  EXPECT_DOUBLE_EQ(acc.trust, 400.0);
  EXPECT_TRUE(accept_step(rule, acc, 5, row(5), 0.980));   // a new best halves the trust
  EXPECT_DOUBLE_EQ(acc.best, 0.980);
  EXPECT_DOUBLE_EQ(acc.trust, 200.0);
}

// The bar is the best accepted outcome less τ, not the start's: steps that each lose a
// little less than τ cannot walk the accepted outcome down.
TEST(Acceptance, AcceptedOutcomesStayWithinToleranceOfTheBest) {
  const AcceptanceRule rule{100.0, 0.005};
  AcceptedIterate acc = accept_initialization(rule, row(2), 0.90);
  double best = 0.90;
  int k = 3;
  for (double in : {0.897, 0.894, 0.8955, 0.891, 0.899, 0.9049, 0.9, 0.8999}) {
    const bool accepted = accept_step(rule, acc, k, row(k), in);
    ++k;
    EXPECT_EQ(accepted, in >= best - 0.005) << in;
    if (accepted) best = std::max(best, in);
    EXPECT_GE(acc.in_target, best - 0.005);
    EXPECT_DOUBLE_EQ(acc.best, best);
  }
  EXPECT_DOUBLE_EQ(best, 0.9049);
}

// trust_weight 0 is the paper's loop: every step is accepted whatever it lands.
TEST(Acceptance, NoTrustRegionAcceptsEveryStep) {
  const AcceptanceRule rule{0.0, 0.005};
  AcceptedIterate acc = accept_initialization(rule, row(2), 0.9);
  EXPECT_TRUE(accept_step(rule, acc, 3, row(3), 0.1));
  EXPECT_EQ(acc.k, 3);
  EXPECT_DOUBLE_EQ(acc.trust, 0.0);
}
