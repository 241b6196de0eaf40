#include "planner/acceptance.h"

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

}  // namespace decant::planner
