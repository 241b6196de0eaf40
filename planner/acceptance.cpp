#include "planner/acceptance.h"

#include <cmath>

#include <algorithm>

namespace decant::planner {

AcceptedIterate accept_initialization(const AcceptanceRule& rule, const Trajectory& q_c2, double in_target) {
  AcceptedIterate acc;
  acc.q = q_c2;
  acc.k = 2;
  acc.in_target = in_target;
  acc.best = in_target;
  acc.trust = rule.trust_weight;
  return acc;
}

double acceptance_bar(const AcceptanceRule& rule, const AcceptedIterate& acc) {
  return rule.trust_weight <= 0 ? -1.0 : acc.best - rule.tolerance;
}

bool accept_step(const AcceptanceRule& rule, AcceptedIterate& acc, int k, const Trajectory& q, double in_target) {
  if (in_target < acceptance_bar(rule, acc)) {
    acc.trust *= 4.0;
    return false;
  }
  if (in_target >= acc.best) acc.trust = std::max(rule.trust_weight, 0.5 * acc.trust);
  acc.q = q;
  acc.k = k;
  acc.in_target = in_target;
  acc.best = std::max(acc.best, in_target);
  return true;
}

const char* stop_reason_name(StopReason r) {
  switch (r) {
    case StopReason::kNone: return "";
    case StopReason::kDeltaQ: return "delta_q";
    case StopReason::kOutcome: return "outcome";
    case StopReason::kMaxIterations: return "max_iterations";
    case StopReason::kInfeasible: return "infeasible";
  }
  return "";
}

StopReason refinement_stop(const StopRule& rule, double delta_q, bool accepted, double start_in_target,
                           double in_target) {
  if (delta_q < rule.stop_delta) return StopReason::kDeltaQ;  // the paper's test comes first
  // A rejected step says nothing about convergence (it is retried, shorter); an accepted
  // one that moved the outcome by less than the tolerance made no measurable progress.
  if (accepted && rule.stop_outcome > 0 && std::abs(in_target - start_in_target) < rule.stop_outcome)
    return StopReason::kOutcome;
  return StopReason::kNone;
}

}  // namespace decant::planner
