// The planning loop's refinement on real scenes (issue 7, "refinement helps"; issue 8,
// "refinement that does not go backwards"): the small pour of
// tests/data/scenes/small_pour.json (iiwa14 tips a small glass of ~730 particles into a
// tank, N = 121) and the bundled cup scene bench/scenes/iiwa_cup_glass.json as it ships
// (1,458 particles at voxel 1 cm, N = 1501, μ = 0.01 Pa·s), Algorithm 1 as the scene sets
// it (io::loop_options_from_scene) with a few refinement iterations.
//
// What is asserted, and why not exact counts: the loop is chaotic (a 6e-17 change of
// c_orient's target once moved small_pour's outcome 47% → 73%), so any engine or
// optimizer change moves each iteration's count. What the loop guarantees whatever the
// engine does is checked exactly: accepted steps never land less than the iterate they
// started from, a rejected step is retried from the accepted iterate with a 4× trust
// weight, and the final trajectory is the best simulated one. What depends on the physics
// is checked against the bar with margin: the bundled cup lands ≥ 90%.
#include <gtest/gtest.h>

#include <iostream>
#include <string>

#include "io/scene.h"
#include "io/scene_to_liquid.h"
#include "io/scene_to_problem.h"
#include "planner/planning_loop.h"

using namespace decant;

namespace {

struct PlanRun {
  io::Scene scene;
  planner::LoopOptions options;
  planner::PlanResult result;
};

// Plans `scene_file` with `max_iterations` refinements and prints each iteration's outcome.
PlanRun plan_scene(const std::string& scene_file, int max_iterations) {
  PlanRun run;
  run.scene = io::load_scene(scene_file);
  run.options = io::loop_options_from_scene(run.scene);
  run.options.max_iterations = max_iterations;
  const planner::PouringProblem problem = io::scene_to_problem(run.scene);
  const planner::LiquidSetup liquid = io::scene_to_liquid(run.scene);
  run.result = planner::plan(problem, liquid, run.options);
  std::cout << run.scene.name << ": in the target";
  for (const auto& it : run.result.iterations)
    if (it.simulated)
      std::cout << " Q_C" << it.k << " " << it.pass.outcome.in_target
                << (it.k >= 3 ? (it.accepted ? " (accepted)" : " (rejected)") : "");
  std::cout << "; final = iteration " << run.result.final_k << "\n";
  return run;
}

// The acceptance rule of planner/acceptance.h, checked on a run's record: each step starts
// from the last accepted iterate with the trust weight the rule gives, a step is accepted
// exactly when it lands at least the best accepted outcome less the tolerance, accepted
// outcomes stay within the tolerance of the best, and the final outcome is the best
// simulated one (≥ Q_C2's).
void expect_acceptance_rule(const PlanRun& run) {
  const auto& its = run.result.iterations;
  ASSERT_GE(its.size(), 2u);
  const double tol = run.options.accept_tolerance;
  int start = 2;
  double best_accepted = its[1].pass.outcome.in_target, trust = run.options.trust_weight, best = best_accepted;
  double start_in = best_accepted;
  const planner::StopRule stop{run.options.stop_delta, run.options.stop_outcome};
  for (std::size_t n = 2; n < its.size(); ++n) {
    const planner::LoopIteration& it = its[n];
    SCOPED_TRACE("iteration " + std::to_string(it.k));
    EXPECT_EQ(it.start_k, start);
    EXPECT_DOUBLE_EQ(it.outcome_change, it.pass.outcome.in_target - start_in);
    // The stopping tests: the loop stops at the first step that meets one, and says which.
    const planner::StopReason why =
        planner::refinement_stop(stop, it.delta_q, it.accepted, start_in, it.pass.outcome.in_target);
    if (n + 1 < its.size()) {
      EXPECT_EQ(why, planner::StopReason::kNone);
    } else if (run.result.stop_reason == planner::StopReason::kInfeasible) {
      EXPECT_FALSE(it.solve.feasible);
    } else if (run.result.converged) {
      EXPECT_EQ(run.result.stop_reason, why);
    } else {
      EXPECT_EQ(why, planner::StopReason::kNone);
      EXPECT_EQ(run.result.stop_reason, planner::StopReason::kMaxIterations);
      EXPECT_EQ(it.k, 2 + run.options.max_iterations);
    }
    EXPECT_DOUBLE_EQ(it.trust_weight, trust);
    EXPECT_DOUBLE_EQ(it.accept_bar, best_accepted - tol);
    best = std::max(best, it.pass.outcome.in_target);
    if (it.pass.outcome.in_target >= best_accepted - tol) {
      EXPECT_TRUE(it.accepted);
      start = it.k;
      start_in = it.pass.outcome.in_target;
      if (it.pass.outcome.in_target >= best_accepted) trust = std::max(run.options.trust_weight, 0.5 * trust);
      best_accepted = std::max(best_accepted, it.pass.outcome.in_target);
    } else {
      EXPECT_FALSE(it.accepted);
      trust *= 4.0;
    }
  }
  EXPECT_DOUBLE_EQ(run.result.final_outcome.in_target, best);
  EXPECT_GE(run.result.final_outcome.in_target, its[1].pass.outcome.in_target);
  for (const auto& it : its)
    if (it.simulated && it.pass.outcome.in_target == best) {
      EXPECT_EQ(run.result.final_k, it.k);  // the first iteration that reached the best
      break;
    }
}

}  // namespace

// Small pour, two refinements: the acceptance rule holds, streamlines were found (the
// refinement had terms to work with), and some liquid lands (Q_C2 measured 47–70% with
// the engines of the last sessions; the bar is far below, to hold through engine changes).
TEST(SceneRefinement, SmallPourNeverAcceptsAWorseStep) {
  const PlanRun run = plan_scene(DECANT_TEST_DATA_DIR "/scenes/small_pour.json", 2);
  ASSERT_TRUE(run.result.feasible) << run.result.infeasible;
  ASSERT_GE(run.result.iterations.size(), 3u);
  EXPECT_GT(run.options.trust_weight, 0.0);  // the scene turns the acceptance rule on
  expect_acceptance_rule(run);
  EXPECT_GT(run.result.iterations[1].pass.valid_streamlines, 0u);
  EXPECT_GT(run.result.final_outcome.in_target, 0.2);
}

// The test: on a bundled scene (the cup with a handle pours water, μ = 0.01 Pa·s,
// into the glass; the scene file as shipped, at its own resolution), the final trajectory
// lands at least 90% of the liquid in the glass and no less than Q_C2, with three
// refinement iterations under the acceptance rule. Measured before the rule, on main at
// d90dc47: Q_C2 97.39%, Q_C3 96.78%, Q_C4 92.73%, Q_C5 98.01%.
TEST(SceneRefinement, BundledCupPoursNinetyPercentIntoTheGlass) {
  const PlanRun run = plan_scene(DECANT_TEST_DATA_DIR "/../../bench/scenes/iiwa_cup_glass.json", 3);
  ASSERT_DOUBLE_EQ(run.scene.liquid.viscosity, 0.01);
  ASSERT_TRUE(run.result.feasible) << run.result.infeasible;
  ASSERT_GE(run.result.iterations.size(), 3u);
  expect_acceptance_rule(run);
  EXPECT_GE(run.result.final_outcome.in_target, 0.9);
}
