#include "io/solve_record_io.h"

#include <cmath>

namespace decant::io {

namespace {

nlohmann::json number(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

nlohmann::json terms_json(const std::vector<planner::TermValue>& terms) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& t : terms) j[t.name] = number(t.value);
  return j;
}

nlohmann::json families_json(const std::vector<planner::FamilyReport>& fams) {
  nlohmann::json j = nlohmann::json::array();
  for (const auto& f : fams)
    j.push_back({{"name", f.name},
                 {"unit", f.unit},
                 {"enforced_as", f.enforced_as},
                 {"worst", number(f.worst.amount)},
                 {"step", f.worst.step},
                 {"where", f.worst.where}});
  return j;
}

}  // namespace

nlohmann::json solve_record_to_json(const planner::SolveRecord& r) {
  nlohmann::json it = nlohmann::json::array();
  for (const auto& i : r.iterations) {
    nlohmann::json cons = nlohmann::json::object();
    for (std::size_t k = 0; k < i.constraint_names.size(); ++k) {
      nlohmann::json v = nlohmann::json::array(), m = nlohmann::json::array();
      for (double x : i.constraint_values.at(k)) v.push_back(number(x));
      for (double x : i.multipliers.at(k)) m.push_back(number(x));
      cons[i.constraint_names[k]] = {{"values", v}, {"multipliers", m}};
    }
    it.push_back({{"outer", i.outer},
                  {"evaluations", i.evaluations},
                  {"seconds", i.seconds},
                  {"objective", number(i.objective)},
                  {"terms", terms_json(i.terms)},
                  {"families", families_json(i.families)},
                  {"constraints", cons},
                  {"rho", number(i.rho)},
                  {"nlopt_feasible", i.nlopt_feasible}});
  }
  return {{"pass", r.pass},
          {"parameterization", r.parameterization},
          {"status", r.status},
          {"feasible", r.feasible},
          {"infeasible", r.infeasible},
          {"variables", r.variables},
          {"evaluations", r.evaluations},
          {"gradient_evaluations", r.gradient_evaluations},
          {"seconds", r.seconds},
          {"seconds_per_evaluation", r.seconds_per_evaluation},
          {"objective", number(r.objective)},
          {"terms", terms_json(r.terms)},
          {"families", families_json(r.families)},
          {"iterations", it}};
}

namespace {
nlohmann::json phase_end_json(const char* pass, const planner::PhaseEndReport& e) {
  return {{"pass", pass},
          {"opening_distance_m", e.opening_distance},
          {"hint_distance_m", e.hint_distance},
          {"horizontal_offset_m", e.horizontal_offset},
          {"height_m", e.height},
          {"axis_tilt_deg", e.axis_tilt_deg}};
}
}  // namespace

nlohmann::json initialization_to_json(const planner::InitializationResult& r) {
  nlohmann::json passes = nlohmann::json::array({solve_record_to_json(r.pass1)});
  nlohmann::json ends = nlohmann::json::array(
      {phase_end_json("pass1", r.pass1_end)});
  if (r.pass2_run) {
    passes.push_back(solve_record_to_json(r.pass2));
    ends.push_back(phase_end_json("pass2", r.pass2_end));
  }
  return {{"feasible", r.feasible},
          {"infeasible", r.infeasible},
          {"seconds", r.seconds},
          {"passes", passes},
          {"phase_end", ends}};
}

}  // namespace decant::io
