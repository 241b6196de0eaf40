// plan.json's iteration records (io/plan_record_io.h): the numerical faults of a pass are
// written per simulated iteration and read back on --resume; records written before the
// field existed read as zero faults. Counts are integers: exact comparisons.
#include "io/plan_record_io.h"

#include <gtest/gtest.h>

#include <string>

#include "kernels/error.h"

using namespace decant;

namespace {

planner::LoopIteration simulated_iteration() {
  planner::LoopIteration it;
  it.k = 3;
  it.delta_q = 0.25;
  it.simulated = true;
  it.pass.outcome = {0.5, 0.25, 0.25, 100};
  it.pass.faults.steps = 120;
  it.pass.faults.pressure_unconverged = 4;
  it.pass.faults.pressure_unconverged_steps = 3;
  it.pass.faults.cfl_overruns = 17;
  it.pass.faults.max_cfl = 2.375;
  it.pass.faults.escaped_particles = 2;
  it.pass.faults.first_escape_step = 88;
  return it;
}

TEST(PlanRecordIo, FaultsOfASimulatedIterationRoundTrip) {
  const nlohmann::json j = io::iteration_to_json(simulated_iteration());
  const auto& f = j.at("faults");
  EXPECT_EQ(f.at("steps"), 120);
  EXPECT_EQ(f.at("non_finite"), 0);
  EXPECT_EQ(f.at("pressure_unconverged"), 4);
  EXPECT_EQ(f.at("pressure_unconverged_steps"), 3);
  EXPECT_EQ(f.at("cfl_overruns"), 17);
  EXPECT_EQ(f.at("max_cfl"), 2.375);
  EXPECT_EQ(f.at("escaped_particles"), 2);
  EXPECT_EQ(f.at("first_escape_step"), 88);
  // Through text, as --resume reads plan.json.
  const planner::LoopIteration back = io::iteration_from_json(nlohmann::json::parse(j.dump(1)));
  EXPECT_EQ(back.pass.faults.steps, 120);
  EXPECT_EQ(back.pass.faults.pressure_unconverged, 4);
  EXPECT_EQ(back.pass.faults.pressure_unconverged_steps, 3);
  EXPECT_EQ(back.pass.faults.cfl_overruns, 17u);
  EXPECT_EQ(back.pass.faults.max_cfl, 2.375);
  EXPECT_EQ(back.pass.faults.escaped_particles, 2u);
  EXPECT_EQ(back.pass.faults.first_escape_step, 88);
}

TEST(PlanRecordIo, UnsimulatedIterationHasNullFaultsAndOldRecordsReadAsNone) {
  planner::LoopIteration first;
  first.k = 1;
  EXPECT_TRUE(io::iteration_to_json(first).at("faults").is_null());
  nlohmann::json old = io::iteration_to_json(simulated_iteration());
  old.erase("faults");  // a plan.json written before the field existed
  const planner::LoopIteration back = io::iteration_from_json(old);
  EXPECT_EQ(back.pass.faults.steps, 0);
  EXPECT_EQ(back.pass.faults.escaped_particles, 0u);
  EXPECT_EQ(back.pass.faults.first_escape_step, -1);
}

TEST(PlanRecordIo, MalformedFaultsNameTheField) {
  nlohmann::json j = io::iteration_to_json(simulated_iteration());
  j["faults"]["cfl_overruns"] = "many";
  try {
    io::iteration_from_json(j);
    FAIL() << "a string count must be refused";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("faults"), std::string::npos) << e.what();
  }
}

}  // namespace

// --resume picks the final trajectory among the recorded iterations too, and the loop
// chooses only feasible solves: the record must bring the solve's ending back.
TEST(PlanRecordIo, SolveFeasibilityRoundTrips) {
  planner::LoopIteration it = simulated_iteration();
  it.solve.feasible = true;
  it.solve.status = "XTOL_REACHED";
  const planner::LoopIteration back = io::iteration_from_json(nlohmann::json::parse(io::iteration_to_json(it).dump(1)));
  EXPECT_TRUE(back.solve.feasible);
  EXPECT_EQ(back.solve.status, "XTOL_REACHED");
  it.solve.feasible = false;
  it.solve.infeasible = "c_coll at step 12";
  const planner::LoopIteration bad = io::iteration_from_json(io::iteration_to_json(it));
  EXPECT_FALSE(bad.solve.feasible);
  EXPECT_EQ(bad.solve.infeasible, "c_coll at step 12");
}
