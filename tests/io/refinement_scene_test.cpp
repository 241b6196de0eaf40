// The planning loop's refinement on real scenes (issue 7, "refinement helps"): the small
// pour of tests/data/scenes/small_pour.json (iiwa14 tips a small glass of ~730 particles
// into a tank, N = 121) and the bundled cup scene bench/scenes/iiwa_cup_glass.json as it
// ships (1,458 particles at voxel 1 cm, N = 1501, μ = 0.01 Pa·s), Algorithm 1 with one
// refinement iteration each.
#include <gtest/gtest.h>

#include <iostream>

#include "io/scene.h"
#include "io/scene_to_liquid.h"
#include "io/scene_to_problem.h"
#include "planner/planning_loop.h"

using namespace decant;

namespace {
planner::LoopOptions loop_options(const io::Scene& scene, int max_iterations) {
  planner::LoopOptions options;
  options.max_iterations = max_iterations;
  options.stop_delta = scene.planner.stop_epsilon;
  options.trust_weight = scene.planner.trust_weight;
  options.streamline.window = scene.planner.window;
  options.streamline.epsilon = scene.planner.fit_epsilon;
  return options;
}
}  // namespace

// The first refinement iteration (k = 3: optimize (1) with (3) from Q_C2's streamlines,
// inside the trust region of the scene's trust_weight) lands more liquid in the target
// than Q_C2 did. Fractions are counts of the same 731 particles, and the simulation is
// deterministic, so the comparison is exact (no tolerance); measured 47.1% -> 68.9%.
// The final trajectory is the best simulated one, so it is at least as good as Q_C3.
TEST(SceneRefinement, FirstRefinementLandsMoreLiquidInTheTarget) {
  const io::Scene scene = io::load_scene(DECANT_TEST_DATA_DIR "/scenes/small_pour.json");
  const planner::PouringProblem problem = io::scene_to_problem(scene);
  const planner::LiquidSetup liquid = io::scene_to_liquid(scene);
  const planner::PlanResult r = planner::plan(problem, liquid, loop_options(scene, 1));
  ASSERT_TRUE(r.feasible) << r.infeasible;
  ASSERT_EQ(r.iterations.size(), 3u);
  const planner::Outcome& q_c2 = r.iterations[1].pass.outcome;
  const planner::Outcome& q_c3 = r.iterations[2].pass.outcome;
  EXPECT_GT(q_c3.in_target, q_c2.in_target) << "Q_C2 " << q_c2.in_target << ", Q_C3 " << q_c3.in_target;
  EXPECT_GE(r.final_outcome.in_target, q_c3.in_target);
  EXPECT_GT(r.iterations[2].pass.valid_streamlines, 0u);
}

// The test: on a bundled scene (the cup with a handle pours water, μ = 0.01 Pa·s,
// into the glass; the scene file as shipped, at its own resolution), the final trajectory
// lands more liquid in the target than Q_C2, and at least 90% of it. The scene's pour
// terms (energies/tilt.h: turn on to 120° through phase 2, no tilt past 50° until the cup
// is over the glass) make Q_C2 pour; three refinement iterations within the trust region
// land part of what Q_C2 spilled (the loop is not monotone: the final trajectory is the
// best simulated one). Counts of the same 1,458 particles, deterministic simulation: exact
// comparisons. Measured on main at d90dc47 (engine of that commit): Q_C2 97.39%, Q_C3
// 96.78%, Q_C4 92.73%, Q_C5 98.01% (final = 5); 42 s at load 5.
TEST(SceneRefinement, BundledCupPoursNinetyPercentIntoTheGlass) {
  const io::Scene scene = io::load_scene(DECANT_TEST_DATA_DIR "/../../bench/scenes/iiwa_cup_glass.json");
  ASSERT_DOUBLE_EQ(scene.liquid.viscosity, 0.01);
  const planner::PouringProblem problem = io::scene_to_problem(scene);
  const planner::LiquidSetup liquid = io::scene_to_liquid(scene);
  const planner::PlanResult r = planner::plan(problem, liquid, loop_options(scene, 3));
  ASSERT_TRUE(r.feasible) << r.infeasible;
  ASSERT_GE(r.iterations.size(), 3u);
  const planner::Outcome& q_c2 = r.iterations[1].pass.outcome;
  EXPECT_GT(r.final_outcome.in_target, q_c2.in_target) << "Q_C2 " << q_c2.in_target << ", final "
                                                       << r.final_outcome.in_target;
  EXPECT_GE(r.final_outcome.in_target, 0.9);
  std::cout << "cup: in the glass";
  for (const auto& it : r.iterations)
    if (it.simulated) std::cout << " Q_C" << it.k << " " << it.pass.outcome.in_target;
  std::cout << "; final = iteration " << r.final_k << "\n";
}
