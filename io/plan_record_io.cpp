#include "io/plan_record_io.h"

#include <cmath>

#include "io/solve_record_io.h"
#include "kernels/error.h"

namespace decant::io {
namespace {
nlohmann::json number(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }
}  // namespace

nlohmann::json outcome_to_json(const planner::Outcome& o) {
  return {{"in_target", o.in_target}, {"in_source", o.in_source}, {"spilled", o.spilled},
          {"particles", o.particles}};
}

nlohmann::json faults_to_json(const engine::FaultTotals& f) {
  return {{"steps", f.steps},
          {"non_finite", f.non_finite},
          {"pressure_unconverged", f.pressure_unconverged},
          {"pressure_unconverged_steps", f.pressure_unconverged_steps},
          {"cfl_overruns", f.cfl_overruns},
          {"max_cfl", number(f.max_cfl)},
          {"escaped_particles", f.escaped_particles},
          {"first_escape_step", f.first_escape_step}};
}

engine::FaultTotals faults_from_json(const nlohmann::json& j) {
  engine::FaultTotals f;
  try {
    f.steps = j.at("steps").get<int>();
    f.non_finite = j.at("non_finite").get<std::size_t>();
    f.pressure_unconverged = j.at("pressure_unconverged").get<long>();
    f.pressure_unconverged_steps = j.at("pressure_unconverged_steps").get<int>();
    f.cfl_overruns = j.at("cfl_overruns").get<std::size_t>();
    f.max_cfl = j.at("max_cfl").is_null() ? NAN : j.at("max_cfl").get<double>();
    f.escaped_particles = j.at("escaped_particles").get<std::size_t>();
    f.first_escape_step = j.at("first_escape_step").get<int>();
  } catch (const nlohmann::json::exception& e) {
    fail("plan record: faults entry is malformed: ", e.what());
  }
  return f;
}

nlohmann::json iteration_to_json(const planner::LoopIteration& it) {
  nlohmann::json energies = nlohmann::json::object();
  for (const auto& t : it.energies) energies[t.name] = number(t.value);
  nlohmann::json j;
  j["k"] = it.k;
  j["energies"] = energies;
  j["delta_q"] = number(it.delta_q);
  if (it.k >= 3) {  // the acceptance rule of planner/planning_loop.h (replayed on --resume, not read back)
    j["start_k"] = it.start_k;
    j["trust_weight"] = number(it.trust_weight);
    j["accept_bar"] = number(it.accept_bar);
    j["accepted"] = it.accepted;
    j["outcome_change"] = number(it.outcome_change);  // in_target − its start iterate's
  }
  j["outcome"] = it.simulated ? outcome_to_json(it.pass.outcome) : nlohmann::json();
  j["seconds"] = {{"simulate", it.pass.simulate_seconds},
                  {"analyse", it.pass.analyse_seconds},
                  {"optimize", it.optimize_seconds},
                  {"wall", it.wall_seconds}};
  j["busy_cores"] = number(it.busy_cores);
  j["streamlines"] = {{"valid", it.pass.valid_streamlines}, {"early_terms", it.pass.early_terms}};
  j["max_pressure_iterations"] = it.pass.max_pressure_iterations;
  j["analyser_bytes"] = it.pass.analyser_bytes;
  j["faults"] = it.simulated ? faults_to_json(it.pass.faults) : nlohmann::json();
  j["solve"] = solve_record_to_json(it.solve);
  return j;
}

nlohmann::json plan_to_json(const planner::PlanResult& r) {
  nlohmann::json j;
  j["schema"] = "decant.plan/1";
  j["feasible"] = r.feasible;
  j["infeasible"] = r.infeasible;
  j["converged"] = r.converged;
  j["stop_reason"] = planner::stop_reason_name(r.stop_reason);  // "" while the loop runs
  j["seconds"] = r.seconds;
  j["iterations"] = nlohmann::json::array();
  for (const auto& it : r.iterations) j["iterations"].push_back(iteration_to_json(it));
  if (!r.iterations.empty() && r.iterations.back().simulated)
    j["final"] = {{"outcome", outcome_to_json(r.final_outcome)}, {"iteration", r.final_k > 0 ? r.final_k : r.iterations.back().k}};
  else
    j["final"] = nlohmann::json();
  return j;
}

planner::LoopIteration iteration_from_json(const nlohmann::json& j) {
  planner::LoopIteration it;
  try {
    it.k = j.at("k").get<int>();
    it.delta_q = j.at("delta_q").is_null() ? NAN : j.at("delta_q").get<double>();
    for (const auto& [name, v] : j.at("energies").items())
      it.energies.push_back({name, v.is_null() ? NAN : v.get<double>()});
    if (!j.at("outcome").is_null()) {
      const auto& o = j.at("outcome");
      it.simulated = true;
      it.pass.outcome.in_target = o.at("in_target").get<double>();
      it.pass.outcome.in_source = o.at("in_source").get<double>();
      it.pass.outcome.spilled = o.at("spilled").get<double>();
      it.pass.outcome.particles = o.at("particles").get<std::size_t>();
    }
    if (j.contains("faults") && !j.at("faults").is_null()) it.pass.faults = faults_from_json(j.at("faults"));
    // The solve's ending: the loop's final choice (the best simulated iteration) considers
    // only feasible solves, so a resumed run must know which of its recorded ones were;
    // without this every resumed iteration read as infeasible and could never be chosen.
    if (j.contains("solve") && j.at("solve").is_object()) {
      const auto& s = j.at("solve");
      it.solve.feasible = s.value("feasible", false);
      it.solve.infeasible = s.value("infeasible", std::string());
      it.solve.status = s.value("status", std::string());
    }
    const auto& s = j.at("seconds");
    it.pass.simulate_seconds = s.at("simulate").get<double>();
    it.pass.analyse_seconds = s.at("analyse").get<double>();
    it.optimize_seconds = s.at("optimize").get<double>();
    it.wall_seconds = s.at("wall").get<double>();
  } catch (const nlohmann::json::exception& e) {
    fail("plan record: iteration entry is malformed: ", e.what());
  }
  return it;
}

}  // namespace decant::io
