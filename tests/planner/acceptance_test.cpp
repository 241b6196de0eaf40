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

// The stopping tests on the paper's four benchmarks' recorded steps (session 5's idle run,
// /tmp/idle5/paper/*/plan.json: ‖ΔQ‖, accepted, start and landed fraction in the target).
TEST(StopRule, PaperCriterionFirstThenAnAcceptedStepThatMovedTheOutcomeLessThanTheTolerance) {
  const StopRule rule{1e-3, 0.005};
  // Bottle μ0.01, k = 3: +7.0% (Q_C2 92.0% → 99.0%): progress, go on.
  EXPECT_EQ(refinement_stop(rule, 0.0049, true, 0.9201, 0.9903), StopReason::kNone);
  // Bottle μ0.01, k = 4: rejected (−0.78%): retried shorter, not a convergence.
  EXPECT_EQ(refinement_stop(rule, 0.0025, false, 0.9903, 0.9825), StopReason::kNone);
  // Bottle μ0.5, k = 3: accepted at −0.03% (99.92% → 99.89%): no measurable progress.
  EXPECT_EQ(refinement_stop(rule, 0.0034, true, 0.99917, 0.99887), StopReason::kOutcome);
  // Cup μ0.5, k = 4: +0.04%: stop; k = 3 (+8.7%) goes on.
  EXPECT_EQ(refinement_stop(rule, 0.0036, true, 0.99879, 0.99915), StopReason::kOutcome);
  EXPECT_EQ(refinement_stop(rule, 0.0069, true, 0.9113, 0.99879), StopReason::kNone);
  // The paper's ‖ΔQ‖ < ε stops whatever the outcome did, even a rejected step.
  EXPECT_EQ(refinement_stop(rule, 0.0009, false, 0.99, 0.90), StopReason::kDeltaQ);
  EXPECT_EQ(refinement_stop(rule, 0.0009, true, 0.90, 0.99), StopReason::kDeltaQ);
  // A change of exactly the tolerance is progress (strict <), either way.
  EXPECT_EQ(refinement_stop(rule, 0.002, true, 0.5, 0.5 + 0.0050001), StopReason::kNone);
  EXPECT_EQ(refinement_stop(rule, 0.002, true, 0.5, 0.5 - 0.0050001), StopReason::kNone);
  // stop_outcome 0 switches the outcome test off: only the paper's test is left.
  const StopRule paper{1e-3, 0.0};
  EXPECT_EQ(refinement_stop(paper, 0.0034, true, 0.99917, 0.99917), StopReason::kNone);
  EXPECT_EQ(refinement_stop(paper, 0.0004, true, 0.99917, 0.99917), StopReason::kDeltaQ);
  EXPECT_STREQ(stop_reason_name(StopReason::kOutcome), "outcome");
  EXPECT_STREQ(stop_reason_name(StopReason::kDeltaQ), "delta_q");
  EXPECT_STREQ(stop_reason_name(StopReason::kMaxIterations), "max_iterations");
}
