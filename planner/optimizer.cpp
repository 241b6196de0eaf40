#include "planner/optimizer.h"

#include <cmath>
#include <sstream>

#include "kernels/error.h"
#include "planner/nlopt_adapter.h"

namespace decant::planner {

namespace {
// Feasibility slack in each family's unit: absorbs the rounding of q_i = q_{i−1} + Δq_i
// (≈ 1e-15 rad) when a velocity bound is active; far below any physical tolerance.
constexpr double kFeasibilitySlack = 1e-9;
}  // namespace

TrajectoryOptimizer::TrajectoryOptimizer(const PouringProblem& problem)
    : problem_(problem), kin_((problem.validate(), problem)) {
  q_.setZero(kin_.steps(), kin_.dofs());
  g_.setZero(kin_.steps(), kin_.dofs());
}

void TrajectoryOptimizer::add_energy(std::unique_ptr<Energy> energy) {
  DECANT_CHECK(energy != nullptr, "optimizer: add_energy got a null energy");
  energies_.push_back(std::move(energy));
}

Energy* TrajectoryOptimizer::energy(const std::string& name) {
  for (auto& e : energies_)
    if (e->name() == name) return e.get();
  return nullptr;
}

bool TrajectoryOptimizer::velocity_is_bound() const {
  return problem_.solver.parameterization == Parameterization::Increments;
}

void TrajectoryOptimizer::to_trajectory(const double* x, Eigen::MatrixXd& q) const {
  const int n = kin_.steps(), d = kin_.dofs();
  q.resize(n, d);
  q.row(0) = problem_.q1.transpose();
  if (velocity_is_bound()) {
    for (int i = 1; i < n; ++i)
      for (int j = 0; j < d; ++j) q(i, j) = q(i - 1, j) + x[(i - 1) * d + j];
  } else {
    for (int i = 1; i < n; ++i)
      for (int j = 0; j < d; ++j) q(i, j) = x[(i - 1) * d + j];
  }
}

void TrajectoryOptimizer::to_variables(const Eigen::MatrixXd& q, double* x) const {
  const int n = kin_.steps(), d = kin_.dofs();
  for (int i = 1; i < n; ++i)
    for (int j = 0; j < d; ++j)
      x[(i - 1) * d + j] = velocity_is_bound() ? q(i, j) - q(i - 1, j) : q(i, j);
}

void TrajectoryOptimizer::gradient_to_variables(const Eigen::MatrixXd& gq, double* gx) const {
  const int n = kin_.steps(), d = kin_.dofs();
  if (velocity_is_bound()) {
    // q_i = q_1 + Σ_{k≤i} Δq_k  =>  ∂E/∂Δq_k = Σ_{i≥k} ∂E/∂q_i.
    for (int j = 0; j < d; ++j) {
      double acc = 0.0;
      for (int i = n - 1; i >= 1; --i) {
        acc += gq(i, j);
        gx[(i - 1) * d + j] = acc;
      }
    }
  } else {
    for (int i = 1; i < n; ++i)
      for (int j = 0; j < d; ++j) gx[(i - 1) * d + j] = gq(i, j);
  }
}

double TrajectoryOptimizer::evaluate(const Eigen::MatrixXd& q, Eigen::MatrixXd* grad,
                                     std::vector<TermValue>* terms) {
  kin_.compute(q);
  if (grad) grad->setZero(kin_.steps(), kin_.dofs());
  if (terms) terms->clear();
  double total = 0.0;
  for (const auto& e : energies_) {
    const double v = e->evaluate(kin_, grad);
    if (!std::isfinite(v))
      fail("optimizer: energy '", e->name(), "' is ", v, "; expected a finite value");
    if (terms) terms->push_back({e->name(), v});
    total += v;
  }
  return total;
}

std::vector<FamilyReport> TrajectoryOptimizer::check(const Eigen::MatrixXd& q, int first,
                                                     int last) {
  kin_.compute(q);
  const bool vb = velocity_is_bound();
  std::vector<FamilyReport> out;
  out.push_back({velocity_.name(), velocity_.unit(), vb ? "bounds" : "constraint",
                 velocity_.worst(kin_, first, last)});
  out.push_back({position_.name(), position_.unit(), vb ? "constraint" : "bounds",
                 position_.worst(kin_, first, last)});
  if (problem_.field)
    out.push_back({clearance_static_.name(), clearance_static_.unit(), "constraint",
                   clearance_static_.worst(kin_, first, last)});
  if (!problem_.spheres.self_pairs.empty())
    out.push_back({clearance_self_.name(), clearance_self_.unit(), "constraint",
                   clearance_self_.worst(kin_, first, last)});
  return out;
}

std::string describe(const FamilyReport& f, double dt) {
  std::ostringstream os;
  os.precision(4);
  if (f.worst.step < 0) {
    os << f.name << ": no constraint";
    return os.str();
  }
  const bool bad = f.worst.amount > kFeasibilitySlack;
  os << f.name << ": " << f.worst.where << (bad ? " violates" : " is within") << " its limit ";
  if (f.name == "clearance_static" || f.name == "clearance_self")
    os << "(safety margin included) ";
  os << (bad ? "by " : "with a slack of ") << std::abs(f.worst.amount) << ' ' << f.unit
     << " at step " << f.worst.step << " (t = " << f.worst.step * dt << " s)";
  if (bad && f.worst.step == 0) os << ", the start configuration q_1, which is fixed";
  return os.str();
}

SolveOutcome TrajectoryOptimizer::solve(const Trajectory& start, const std::string& pass) {
  const int n = kin_.steps(), d = kin_.dofs();
  if (start.steps() != n || start.dofs() != d)
    fail("optimizer: the start trajectory is ", start.steps(), " x ", start.dofs(),
         "; expected N x D = ", n, " x ", d);
  start.validate();
  if ((start.q.row(0) - problem_.q1.transpose()).cwiseAbs().maxCoeff() != 0.0)
    fail("optimizer: row 0 of the start trajectory must equal q_1 (the Dirichlet condition)");
  const SolverOptions& so = problem_.solver;
  const int nv = (n - 1) * d;
  const int blocks = std::min(so.constraint_blocks, n - 1);
  const bool vb = velocity_is_bound();

  NlpProblem nlp;
  nlp.n = nv;
  nlp.lower.resize(nv);
  nlp.upper.resize(nv);
  for (int i = 1; i < n; ++i)
    for (int j = 0; j < d; ++j) {
      const int k = (i - 1) * d + j;
      if (vb) {
        const double step = problem_.velocity[j] * problem_.dt;  // may be +inf
        nlp.lower[k] = -step;
        nlp.upper[k] = step;
      } else {
        nlp.lower[k] = problem_.lower[j];
        nlp.upper[k] = problem_.upper[j];
      }
    }
  long evaluations = 0;
  nlp.objective = [this, &pass, &evaluations](const double* x, double* grad) {
    if (cancelled_ && cancelled_())
      throw Cancelled("cancelled during the optimization of " + pass + " after " + std::to_string(evaluations) +
                      " evaluations");
    ++evaluations;
    to_trajectory(x, q_);
    const double f = evaluate(q_, grad ? &g_ : nullptr);
    if (grad) gradient_to_variables(g_, grad);
    return f;
  };
  std::vector<const ConstraintFamily*> hard;
  hard.push_back(vb ? static_cast<const ConstraintFamily*>(&position_) : &velocity_);
  if (problem_.field) hard.push_back(&clearance_static_);
  if (!problem_.spheres.self_pairs.empty()) hard.push_back(&clearance_self_);
  std::vector<std::vector<Eigen::MatrixXd>> block_grads(hard.size());
  for (std::size_t f = 0; f < hard.size(); ++f) {
    block_grads[f].assign(blocks, Eigen::MatrixXd::Zero(n, d));
    const ConstraintFamily* fam = hard[f];
    auto* bg = &block_grads[f];
    nlp.inequalities.push_back(
        {fam->name(), blocks, fam->tolerance(), [this, fam, bg, blocks, nv](const double* x, double* c, double* grad) {
           to_trajectory(x, q_);
           kin_.compute(q_);
           fam->aggregate(kin_, blocks, c, grad ? bg : nullptr);
           if (grad)
             for (int b = 0; b < blocks; ++b)
               gradient_to_variables((*bg)[b], grad + static_cast<std::size_t>(b) * nv);
         }});
  }

  SolveOutcome out;
  SolveRecord& rec = out.record;
  rec.pass = pass;
  rec.parameterization = vb ? "increments" : "positions";
  rec.variables = nv;

  // q_1 is fixed: if it violates anything, no trajectory can be feasible.
  for (const FamilyReport& f : check(start.q, 0, 0))
    if (f.worst.amount > kFeasibilitySlack) {
      rec.infeasible += rec.infeasible.empty() ? "infeasible: the start configuration q_1 "
                                                 "(step 0, fixed) violates a requirement: "
                                               : "; ";
      rec.infeasible += describe(f, problem_.dt);
    }
  if (!rec.infeasible.empty()) {
    rec.status = "start_infeasible";
    rec.feasible = false;
    out.trajectory = start;
    rec.objective = evaluate(start.q, nullptr, &rec.terms);
    rec.families = check(start.q);
    return out;
  }
  Eigen::MatrixXd qobs(n, d);
  NlpObserver observer = [&](const NlpOuterIteration& it, const double* x) {
    IterationRecord r;
    r.outer = it.index;
    r.evaluations = it.evaluations;
    r.seconds = it.seconds;
    to_trajectory(x, qobs);
    r.objective = evaluate(qobs, nullptr, &r.terms);
    r.families = check(qobs);
    for (const auto* f : hard) r.constraint_names.push_back(f->name());
    r.constraint_values = it.constraints;
    r.multipliers = it.multipliers;
    r.rho = it.rho;
    r.nlopt_feasible = it.feasible;
    rec.iterations.push_back(std::move(r));
  };

  std::vector<double> x0(nv);
  to_variables(start.q, x0.data());
  NlpOptions no;
  no.max_evaluations = so.max_evaluations;
  no.max_seconds = so.max_seconds;
  no.max_outer_iterations = so.max_outer_iterations;
  no.ftol_rel = so.ftol_rel;
  no.xtol_rel = so.xtol_rel;
  no.inner_ftol_rel = so.inner_ftol_rel;
  no.inner_max_evaluations = so.inner_max_evaluations;
  no.lbfgs_memory = so.lbfgs_memory;
  const NlpResult res = solve_auglag(nlp, std::move(x0), no, observer);

  out.trajectory.dt = problem_.dt;
  out.trajectory.joint_names = problem_.robot.dof_names();
  to_trajectory(res.x.data(), out.trajectory.q);
  out.trajectory.validate();
  rec.status = res.status;
  rec.evaluations = res.evaluations;
  rec.gradient_evaluations = res.gradient_evaluations;
  rec.seconds = res.seconds;
  rec.seconds_per_evaluation = res.evaluations > 0 ? res.seconds / res.evaluations : 0.0;
  rec.objective = evaluate(out.trajectory.q, nullptr, &rec.terms);
  rec.families = check(out.trajectory.q);
  rec.feasible = true;
  for (const FamilyReport& f : rec.families)
    if (f.worst.amount > kFeasibilitySlack) {
      if (rec.feasible) rec.infeasible = "infeasible: ";
      else rec.infeasible += "; ";
      rec.feasible = false;
      rec.infeasible += describe(f, problem_.dt);
    }
  if (!rec.feasible) rec.infeasible += " (NLopt ended with '" + rec.status + "')";
  return out;
}

}  // namespace decant::planner
