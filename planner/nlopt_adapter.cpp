// The only file that includes nlopt.hpp (ARCHITECTURE.md: one adapter to NLopt).
#include "planner/nlopt_adapter.h"

#include <nlopt.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <memory>
#include <new>
#include <stdexcept>

#include "kernels/error.h"

namespace decant::planner {

namespace {

using Clock = std::chrono::steady_clock;

const char* result_name(int code) {
  switch (code) {
    case NLOPT_SUCCESS: return "success";
    case NLOPT_STOPVAL_REACHED: return "stopval_reached";
    case NLOPT_FTOL_REACHED: return "ftol_reached";
    case NLOPT_XTOL_REACHED: return "xtol_reached";
    case NLOPT_MAXEVAL_REACHED: return "max_evaluations";
    case NLOPT_MAXTIME_REACHED: return "max_time";
    case NLOPT_FAILURE: return "failure";
    case NLOPT_INVALID_ARGS: return "invalid_args";
    case NLOPT_OUT_OF_MEMORY: return "out_of_memory";
    case NLOPT_ROUNDOFF_LIMITED: return "roundoff_limited";
    case NLOPT_FORCED_STOP: return "forced_stop";
    default: return "unknown";
  }
}

struct Context {
  const NlpProblem* problem = nullptr;
  const NlpOptions* options = nullptr;
  const NlpObserver* observer = nullptr;
  nlopt::opt* opt = nullptr;
  Clock::time_point start;
  int evaluations = 0;
  int gradient_evaluations = 0;
  std::exception_ptr error;
  std::string stop_reason;
  // Mirror of AUGLAG's multiplier state (see nlopt_adapter.h).
  bool has_constraints = false;
  bool initial_seen = false;
  double rho = 0.0;
  double icm_prev = HUGE_VAL;
  int outer_done = 0;
  std::vector<std::vector<double>> mu, c;
  std::vector<NlpOuterIteration> outer;

  double seconds() const { return std::chrono::duration<double>(Clock::now() - start).count(); }
};

struct FamilyContext {
  Context* ctx;
  int family;
};

void check_finite(const double* v, std::size_t count, const char* what, const std::string& name,
                  int evaluation) {
  for (std::size_t k = 0; k < count; ++k)
    if (!std::isfinite(v[k]))
      fail("optimizer: ", what, " of '", name, "' is ", v[k], " (entry ", k, ") at evaluation ",
           evaluation, "; expected a finite number");
}

// An outer-iteration boundary: evaluate the families at x and mirror AUGLAG's update.
void boundary(Context& ctx, const double* x, double f) {
  const auto& fam = ctx.problem->inequalities;
  NlpOuterIteration it;
  bool feasible = true;
  for (std::size_t k = 0; k < fam.size(); ++k) {
    if (fam[k].m == 0) continue;
    fam[k].evaluate(x, ctx.c[k].data(), nullptr);
    check_finite(ctx.c[k].data(), ctx.c[k].size(), "constraint value", fam[k].name,
                 ctx.evaluations);
    for (double v : ctx.c[k]) feasible = feasible && v <= fam[k].tolerance;
  }
  if (ctx.has_constraints && !ctx.initial_seen) {
    ctx.initial_seen = true;
    double con2 = 0.0;
    for (const auto& cf : ctx.c)
      for (double v : cf)
        if (v > 0) con2 += v * v;
    const double r = 2.0 * std::fabs(f) / con2;  // same expression and macros as auglag.c
    const double lo = 10.0 < r ? 10.0 : r;
    ctx.rho = 1e-6 > lo ? 1e-6 : lo;
    it.index = 0;
    it.icm = HUGE_VAL;
  } else {
    double icm = 0.0;
    for (std::size_t k = 0; k < fam.size(); ++k)
      for (std::size_t e = 0; e < ctx.c[k].size(); ++e) {
        const double v = ctx.c[k][e];
        double& mu = ctx.mu[k][e];
        const double newmu = mu + ctx.rho * v;
        icm = std::max(icm, std::fabs(std::max(v, -mu / ctx.rho)));
        mu = std::min(std::max(0.0, newmu), 1e20);
      }
    if (icm > 0.5 * ctx.icm_prev) ctx.rho *= 10.0;
    ctx.icm_prev = icm;
    it.index = ++ctx.outer_done;
    it.icm = icm;
  }
  it.evaluations = ctx.evaluations;
  it.seconds = ctx.seconds();
  it.objective = f;
  it.constraints = ctx.c;
  it.multipliers = ctx.mu;
  it.rho = ctx.rho;
  it.feasible = feasible;
  ctx.outer.push_back(it);
  if (*ctx.observer) (*ctx.observer)(ctx.outer.back(), x);
}

double objective_cb(unsigned n, const double* x, double* grad, void* data) {
  Context& ctx = *static_cast<Context*>(data);
  if (ctx.error) {
    ctx.opt->force_stop();
    return HUGE_VAL;
  }
  try {
    if (grad && ctx.outer_done >= ctx.options->max_outer_iterations) {
      ctx.stop_reason = "max_outer_iterations";
      ctx.opt->force_stop();
      return HUGE_VAL;
    }
    ++ctx.evaluations;
    if (grad) ++ctx.gradient_evaluations;
    const double f = ctx.problem->objective(x, grad);
    check_finite(&f, 1, "value", "objective", ctx.evaluations);
    if (grad) check_finite(grad, n, "gradient", "objective", ctx.evaluations);
    if (!grad) boundary(ctx, x, f);
    return f;
  } catch (...) {
    ctx.error = std::current_exception();
    ctx.opt->force_stop();
    return HUGE_VAL;
  }
}

void constraint_cb(unsigned m, double* result, unsigned n, const double* x, double* grad,
                   void* data) {
  FamilyContext& fc = *static_cast<FamilyContext*>(data);
  Context& ctx = *fc.ctx;
  std::fill(result, result + m, 0.0);
  if (ctx.error) {
    ctx.opt->force_stop();
    return;
  }
  try {
    const NlpFamily& f = ctx.problem->inequalities[fc.family];
    f.evaluate(x, result, grad);
    check_finite(result, m, "constraint value", f.name, ctx.evaluations);
    if (grad) check_finite(grad, static_cast<std::size_t>(m) * n, "constraint gradient", f.name,
                           ctx.evaluations);
  } catch (...) {
    ctx.error = std::current_exception();
    ctx.opt->force_stop();
  }
}

}  // namespace

NlpResult solve_auglag(const NlpProblem& problem, std::vector<double> x0,
                       const NlpOptions& options, const NlpObserver& observer) {
  const int n = problem.n;
  if (n <= 0) fail("optimizer: the problem has ", n, " variables; expected at least 1");
  if (static_cast<int>(problem.lower.size()) != n || static_cast<int>(problem.upper.size()) != n)
    fail("optimizer: bounds have ", problem.lower.size(), " and ", problem.upper.size(),
         " entries; expected n = ", n);
  if (static_cast<int>(x0.size()) != n)
    fail("optimizer: the start has ", x0.size(), " entries; expected n = ", n);
  if (!problem.objective) fail("optimizer: the problem has no objective");
  for (int k = 0; k < n; ++k) {
    if (!(problem.lower[k] <= problem.upper[k]))
      fail("optimizer: bound ", k, " has lower ", problem.lower[k], " > upper ", problem.upper[k]);
    if (!std::isfinite(x0[k])) fail("optimizer: start entry ", k, " is ", x0[k]);
    x0[k] = std::clamp(x0[k], problem.lower[k], problem.upper[k]);
  }
  if (options.max_outer_iterations < 1)
    fail("optimizer: max_outer_iterations must be >= 1, got ", options.max_outer_iterations);

  nlopt::opt opt(nlopt::AUGLAG, static_cast<unsigned>(n));
  nlopt::opt local(nlopt::LD_LBFGS, static_cast<unsigned>(n));
  local.set_ftol_rel(options.inner_ftol_rel);
  local.set_maxeval(options.inner_max_evaluations);
  local.set_vector_storage(static_cast<unsigned>(options.lbfgs_memory));
  opt.set_local_optimizer(local);
  opt.set_lower_bounds(problem.lower);
  opt.set_upper_bounds(problem.upper);
  opt.set_ftol_rel(options.ftol_rel);
  opt.set_xtol_rel(options.xtol_rel);
  opt.set_maxeval(options.max_evaluations);
  opt.set_maxtime(options.max_seconds);

  Context ctx;
  ctx.problem = &problem;
  ctx.options = &options;
  ctx.observer = &observer;
  ctx.opt = &opt;
  ctx.c.resize(problem.inequalities.size());
  ctx.mu.resize(problem.inequalities.size());
  std::vector<FamilyContext> fctx;
  fctx.reserve(problem.inequalities.size());
  for (std::size_t k = 0; k < problem.inequalities.size(); ++k) {
    const NlpFamily& f = problem.inequalities[k];
    if (f.m < 0) fail("optimizer: constraint family '", f.name, "' has ", f.m, " entries");
    if (!f.evaluate && f.m > 0) fail("optimizer: constraint family '", f.name, "' has no function");
    ctx.c[k].assign(f.m, 0.0);
    ctx.mu[k].assign(f.m, 0.0);
    fctx.push_back({&ctx, static_cast<int>(k)});
    if (f.m == 0) continue;
    ctx.has_constraints = true;
    opt.add_inequality_mconstraint(constraint_cb, &fctx.back(),
                                   std::vector<double>(f.m, f.tolerance));
  }
  opt.set_min_objective(objective_cb, &ctx);

  NlpResult result;
  ctx.start = Clock::now();
  double f = HUGE_VAL;
  try {
    result.code = static_cast<int>(opt.optimize(x0, f));
    result.status = result_name(result.code);
  } catch (const nlopt::forced_stop&) {
    if (ctx.error) std::rethrow_exception(ctx.error);
    result.code = NLOPT_FORCED_STOP;
    result.status = ctx.stop_reason.empty() ? "forced_stop" : ctx.stop_reason;
  } catch (const nlopt::roundoff_limited&) {
    if (ctx.error) std::rethrow_exception(ctx.error);
    result.code = NLOPT_ROUNDOFF_LIMITED;
    result.status = "roundoff_limited";
  } catch (const std::invalid_argument& e) {
    if (ctx.error) std::rethrow_exception(ctx.error);
    fail("optimizer: NLopt rejected the problem (", e.what(), ") after ", ctx.evaluations,
         " evaluations");
  } catch (const std::bad_alloc&) {
    throw;
  } catch (const std::runtime_error&) {
    if (ctx.error) std::rethrow_exception(ctx.error);
    // NLOPT_FAILURE: in practice L-BFGS's line search found no decrease (at the optimum
    // to round-off, or at a kink). AUGLAG has kept its best point in x0: a status, and
    // the caller judges the point by its record.
    result.code = NLOPT_FAILURE;
    result.status = "failure";
  }
  if (ctx.error) std::rethrow_exception(ctx.error);
  result.x = std::move(x0);
  result.objective = problem.objective(result.x.data(), nullptr);
  result.evaluations = ctx.evaluations;
  result.gradient_evaluations = ctx.gradient_evaluations;
  result.seconds = ctx.seconds();
  result.outer = std::move(ctx.outer);
  return result;
}

}  // namespace decant::planner
