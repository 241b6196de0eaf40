// Numerical faults (issue 10, engine/faults.h): each is counted in StepStats; NaN/Inf, a
// pressure solve that fails and a CFL overrun beyond the substep limit stop the pass with
// an error naming the step and the kernel. Counts are exact integers: no tolerance.
#include "engine/faults.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "engine/simulator.h"
#include "kernels/error.h"
#include "kernels/level_set.h"
#include "kernels/seed.h"
#include "tests/engine/test_support.h"

using namespace decant;
using namespace decant::engine;
using kernels::Vec3f;
using test_support::seed_box;

namespace {

std::shared_ptr<FluidModel> small_model() {
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = 0.05;
  model->domain = Eigen::AlignedBox3d(Eigen::Vector3d(-0.5, -0.5, -0.5), Eigen::Vector3d(0.5, 0.5, 0.5));
  return model;
}

std::string error_of(Simulator& sim) {
  try {
    sim.step();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// NaN in a particle position: the first kernel that reads it fails, naming step and kernel,
// and the failed step's stats keep the count.
TEST(Faults, NonFinitePositionNamesStepKernelAndIsCounted) {
  auto model = small_model();
  FluidState st = make_state(*model, seed_box(Eigen::Vector3d(-0.1, -0.1, -0.4), Eigen::Vector3d(0.1, 0.1, -0.2), 0.05));
  st.velocity[3].z = std::numeric_limits<float>::infinity();
  Simulator sim(model, std::move(st));
  const std::string m = error_of(sim);
  EXPECT_NE(m.find("step 0"), std::string::npos) << m;
  EXPECT_NE(m.find("kernel '"), std::string::npos) << m;
  EXPECT_NE(m.find("non-finite"), std::string::npos) << m;
  EXPECT_GE(sim.state().stats.non_finite, 1u);
}

// A CFL overrun beyond the substep limit: 40 m/s at voxel 0.05 and CFL 2 needs 4 substeps
// per 1/100 s step; with max_substeps = 2 the step is refused, naming the kernel.
TEST(Faults, SubstepLimitNamesStepAndKernel) {
  auto model = small_model();
  model->max_substeps = 2;
  auto x = seed_box(Eigen::Vector3d(-0.1, -0.1, -0.1), Eigen::Vector3d(0.1, 0.1, 0.1), 0.05);
  std::vector<Vec3f> v(x.size(), Vec3f{40.0f, 0.0f, 0.0f});
  Simulator sim(model, make_state(*model, std::move(x), std::move(v)));
  const std::string m = error_of(sim);
  EXPECT_NE(m.find("step 0"), std::string::npos) << m;
  EXPECT_NE(m.find("kernel 'grid to particles + advect'"), std::string::npos) << m;
  EXPECT_NE(m.find("more than 2 substeps"), std::string::npos) << m;
}

// A pressure solve allowed one Jacobi-PCG iteration at tolerance 1e-12 cannot converge on a
// 0.3 m column of liquid: its residual stays far above 1e-2, which stops the pass.
TEST(Faults, PressureThatDoesNotConvergeStopsThePass) {
  auto model = small_model();
  model->preconditioner = kernels::Preconditioner::kJacobi;
  model->pressure_max_iterations = 1;
  model->pressure_tolerance = 1e-12;
  Simulator sim(model, make_state(*model, seed_box(Eigen::Vector3d(-0.2, -0.2, -0.5), Eigen::Vector3d(0.2, 0.2, -0.2), 0.05)));
  const std::string m = error_of(sim);
  EXPECT_NE(m.find("step 0 substep 1, kernel 'pressure': the solve did not converge"), std::string::npos) << m;
  EXPECT_EQ(sim.state().stats.pressure_unconverged, 1);
}

TEST(Faults, PressureAboveToleranceIsCountedBelowTheFailLimit) {
  StepStats st;
  st.step = 7;
  kernels::PressureResult r;
  r.unknowns = 100;
  r.iterations = 1000;
  r.residual = 1e-4;  // above 1e-5, below kPressureFailResidual: counted only
  EXPECT_NO_THROW(check_pressure_solve(r, 1e-5, 1000, 0, st));
  EXPECT_EQ(st.pressure_unconverged, 1);
  r.residual = 1e-6;  // converged: not counted
  EXPECT_NO_THROW(check_pressure_solve(r, 1e-5, 1000, 0, st));
  EXPECT_EQ(st.pressure_unconverged, 1);
  r.residual = std::numeric_limits<double>::quiet_NaN();
  try {
    check_pressure_solve(r, 1e-5, 1000, 2, st);
    FAIL() << "a NaN residual must stop the pass";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("step 7 substep 3, kernel 'pressure'"), std::string::npos) << e.what();
  }
}

TEST(Faults, CflOverrunsAndEscapesAreCounted) {
  StepStats st;
  const std::vector<Vec3f> before{{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};
  const std::vector<Vec3f> after{{0.05f, 0, 0}, {0.25f, 0, 0}, {0, 0, -2.0f}};  // 1, 5, 40 voxels of 0.05 m
  count_cfl_overruns(after, before, 0.05, 2.0, st, true);
  EXPECT_EQ(st.cfl_overruns, 2u);
  EXPECT_NEAR(st.max_cfl, 40.0, 1e-4);  // float positions: 1e-4 voxel
  const Eigen::AlignedBox3d domain(Eigen::Vector3d(-1, -1, -1), Eigen::Vector3d(1, 1, 1));
  count_escaped(after, domain, 0.05, st, true);
  EXPECT_EQ(st.escaped_particles, 1u);  // z = -2 is 1 m below the floor
  count_escaped(after, std::nullopt, 0.05, st, false);  // open space: nothing escapes
  EXPECT_EQ(st.escaped_particles, 1u);
}

// A normal pass counts nothing fatal: a dam-break column in a box keeps every particle
// inside the walls (the push-out against the domain) for 20 steps.
TEST(Faults, ColumnInABoxStaysInside) {
  auto model = small_model();
  Simulator sim(model, make_state(*model, seed_box(Eigen::Vector3d(-0.45, -0.45, -0.45), Eigen::Vector3d(-0.1, 0.45, 0.2), 0.05)));
  for (int i = 0; i < 20; ++i) {
    const StepStats& s = sim.step();
    EXPECT_EQ(s.escaped_particles, 0u) << "step " << i;
    EXPECT_EQ(s.non_finite, 0u);
  }
}

// FaultTotals (what plan.json, simulate.json and `decant bench --json` report) sums the
// per-step counts, keeps the largest CFL and the most particles outside at once, and the
// first step with one outside.
TEST(Faults, TotalsSumCountsAndKeepMaxima) {
  FaultTotals f;
  StepStats a, b, c;
  a.step = 0;
  a.pressure_unconverged = 2;
  a.cfl_overruns = 5;
  a.max_cfl = 2.5;
  b.step = 1;
  b.escaped_particles = 3;
  b.max_cfl = 1.0;
  c.step = 2;
  c.escaped_particles = 2;
  c.pressure_unconverged = 1;
  c.cfl_overruns = 1;
  for (const StepStats* s : {&a, &b, &c}) f.add(*s);
  EXPECT_EQ(f.steps, 3);
  EXPECT_EQ(f.pressure_unconverged, 3);
  EXPECT_EQ(f.pressure_unconverged_steps, 2);
  EXPECT_EQ(f.cfl_overruns, 6u);
  EXPECT_EQ(f.max_cfl, 2.5);
  EXPECT_EQ(f.escaped_particles, 3u);
  EXPECT_EQ(f.first_escape_step, 1);
  EXPECT_EQ(f.non_finite, 0u);
}

// A solid that reaches through the domain wall (here a slab x in [0.1, 0.6] against the wall
// at x = 0.5): liquid inside it near its outer face is pushed out through that face, the
// wall pushes it back into the slab, and after the push-out's three passes it ends outside
// the walls. The step counts it and the totals of the run report it from step 0 on.
TEST(Faults, LiquidPushedThroughTheWallByASolidIsCountedAsEscaped) {
  auto model = small_model();
  const Eigen::Vector3d lo(0.1, -0.6, -0.6), hi(0.6, 0.6, 0.6);
  SolidModel slab;
  slab.name = "slab";
  slab.level_set = kernels::LevelSet::from_function(
      [&](const Eigen::Vector3d& x) { return kernels::sdf::box(x, lo, hi); },
      lo - Eigen::Vector3d::Constant(0.2), hi + Eigen::Vector3d::Constant(0.2), model->voxel_size);
  model->solids.push_back(slab);
  // Liquid in x in [-0.45, -0.2] (free) and [0.4, 0.5] (inside the slab, 0.1–0.2 m from its
  // outer face and 0.3 m from its inner one: pushed outward).
  auto x = seed_box(Eigen::Vector3d(-0.45, -0.2, -0.45), Eigen::Vector3d(-0.2, 0.2, -0.2), 0.05);
  auto inside = seed_box(Eigen::Vector3d(0.4, -0.2, -0.45), Eigen::Vector3d(0.5, 0.2, -0.2), 0.05);
  x.insert(x.end(), inside.begin(), inside.end());
  ASSERT_GT(inside.size(), 0u);
  Simulator sim(model, make_state(*model, std::move(x)));
  FaultTotals f;
  for (int i = 0; i < 3; ++i) f.add(sim.step());
  EXPECT_GE(f.escaped_particles, 1u);
  EXPECT_LE(f.escaped_particles, inside.size());  // the free liquid stays inside
  EXPECT_EQ(f.first_escape_step, 0);
  EXPECT_EQ(f.non_finite, 0u);
}

}  // namespace
