// The planning loop's refinement on a real scene (issue 7, "refinement helps"): the small
// pour of tests/data/scenes/small_pour.json (iiwa14 tips a small glass of ~730 particles
// into a tank, N = 121), Algorithm 1 with one refinement iteration.
#include <gtest/gtest.h>

#include "io/scene.h"
#include "io/scene_to_liquid.h"
#include "io/scene_to_problem.h"
#include "planner/planning_loop.h"

using namespace decant;

// The first refinement iteration (k = 3: optimize (1) with (3) from Q_C2's streamlines,
// inside the trust region of the scene's trust_weight) lands more liquid in the target
// than Q_C2 did. Fractions are counts of the same 731 particles, and the simulation is
// deterministic, so the comparison is exact (no tolerance); measured 47.1% -> 68.9%.
// The final trajectory is the best simulated one, so it is at least as good as Q_C3.
TEST(SceneRefinement, FirstRefinementLandsMoreLiquidInTheTarget) {
  const io::Scene scene = io::load_scene(DECANT_TEST_DATA_DIR "/scenes/small_pour.json");
  const planner::PouringProblem problem = io::scene_to_problem(scene);
  const planner::LiquidSetup liquid = io::scene_to_liquid(scene);
  planner::LoopOptions options;
  options.max_iterations = 1;
  options.stop_delta = scene.planner.stop_epsilon;
  options.trust_weight = scene.planner.trust_weight;
  options.streamline.window = scene.planner.window;
  options.streamline.epsilon = scene.planner.fit_epsilon;
  const planner::PlanResult r = planner::plan(problem, liquid, options);
  ASSERT_TRUE(r.feasible) << r.infeasible;
  ASSERT_EQ(r.iterations.size(), 3u);
  const planner::Outcome& q_c2 = r.iterations[1].pass.outcome;
  const planner::Outcome& q_c3 = r.iterations[2].pass.outcome;
  EXPECT_GT(q_c3.in_target, q_c2.in_target) << "Q_C2 " << q_c2.in_target << ", Q_C3 " << q_c3.in_target;
  EXPECT_GE(r.final_outcome.in_target, q_c3.in_target);
  EXPECT_GT(r.iterations[2].pass.valid_streamlines, 0u);
}
