#include "planner/initialization.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <sstream>

#include "planner/energies/obstacle.h"
#include "planner/energies/pouring.h"
#include "planner/energies/smooth.h"
#include "planner/energies/tilt.h"

namespace decant::planner {

void add_initialization_energies(TrajectoryOptimizer& opt, const PouringProblem& problem,
                                 double hint_weight) {
  const EnergyWeights& w = problem.weights;
  opt.add_energy(std::make_unique<ObstacleEnergy>(ObstacleEnergy::Part::Static, w.obstacle));
  opt.add_energy(std::make_unique<ObstacleEnergy>(ObstacleEnergy::Part::Self, w.self));
  opt.add_energy(std::make_unique<SmoothEnergy>(w.smooth));
  opt.add_energy(std::make_unique<OrientEnergy>(w.orient));
  opt.add_energy(std::make_unique<DirectionEnergy>(w.dir));
  if (hint_weight > 0) opt.add_energy(std::make_unique<HintEnergy>(hint_weight));
  // The pour terms of energies/tilt.h (0: off, the paper). c_hold extends c_hint over
  // phase 2, so it is an initialization term like c_hint. c_tilt: add_phase2_energies.
  if (w.spill > 0) opt.add_energy(std::make_unique<SpillGuardEnergy>(w.spill));
  if (w.hold > 0 && hint_weight > 0) opt.add_energy(std::make_unique<HoldEnergy>(w.hold));
}

void add_phase2_energies(TrajectoryOptimizer& opt, const PouringProblem& problem) {
  if (problem.weights.tilt > 0) opt.add_energy(std::make_unique<TiltScheduleEnergy>(problem.weights.tilt));
}

PhaseEndReport phase_end(TrajectoryKinematics& kin, const Eigen::MatrixXd& q) {
  kin.compute(q);
  const int p = kin.problem().phase_steps();
  PhaseEndReport r;
  const Eigen::Vector3d off = kin.opening(p) - kin.problem().target_opening;
  r.opening_distance = off.norm();
  r.hint_distance = (kin.opening(p) - kin.problem().hint_target()).norm();
  r.horizontal_offset = off.head<2>().norm();
  r.height = off.z();
  const double az = std::clamp(kin.axis(p).z() / kin.axis(p).norm(), -1.0, 1.0);
  r.axis_tilt_deg = std::abs(std::asin(az)) * 180.0 / std::numbers::pi;
  return r;
}

InitializationResult initialize(const PouringProblem& problem, const std::function<bool()>& cancelled) {
  const auto t0 = std::chrono::steady_clock::now();
  InitializationResult res;
  TrajectoryOptimizer opt(problem);
  opt.set_cancel(cancelled);
  add_initialization_energies(opt, problem, problem.hint_weight_pass1);
  auto* hint = static_cast<HintEnergy*>(opt.energy("hint"));

  const Trajectory start = Trajectory::constant(problem.q1, problem.duration, problem.dt,
                                                problem.robot.dof_names());
  SolveOutcome p1 = opt.solve(start, "pass1");
  res.q_c1 = std::move(p1.trajectory);
  res.pass1 = std::move(p1.record);
  res.pass1_end = phase_end(opt.kinematics(), res.q_c1.q);
  auto done = [&] {
    res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return res;
  };
  const int p = problem.phase_steps();
  if (!res.pass1.feasible) {
    res.infeasible = "pass 1 (w = " + std::to_string(problem.hint_weight_pass1) + ") " +
                     res.pass1.infeasible;
    return done();
  }
  if (res.pass1_end.hint_distance > problem.reach_tolerance) {
    std::ostringstream os;
    os.precision(4);
    os << "after pass 1 (w = " << problem.hint_weight_pass1
       << ") the source opening centre is " << res.pass1_end.hint_distance << " m from "
       << (problem.hint_height > 0 ? "the hint target (" + std::to_string(problem.hint_height) +
                                         " m above the target opening centre)"
                                   : std::string("the target opening centre"))
       << " at step P = " << p << " (t = " << p * problem.dt
       << " s); wanted <= " << problem.reach_tolerance
       << " m while the limits and clearances hold (NLopt ended with '" << res.pass1.status
       << "' after " << res.pass1.evaluations << " evaluations)";
    if (res.pass1_end.hint_distance > problem.reach_limit) {
      // Farther than the reach limit: the target is out of reach; no pass 2.
      res.infeasible = "infeasible: target out of reach: " + os.str() + "; the limit is " +
                       std::to_string(problem.reach_limit) + " m";
      return done();
    }
    // Within the limit but not the tolerance: recorded; pass 2 and the simulation-guided
    // refinement go on from here.
    res.reach_warning = os.str();
  }

  if (hint) hint->set_weight(problem.hint_weight_pass2);
  add_phase2_energies(opt, problem);
  SolveOutcome p2 = opt.solve(res.q_c1, "pass2");
  res.pass2_run = true;
  res.q_c2 = std::move(p2.trajectory);
  res.pass2 = std::move(p2.record);
  res.pass2_end = phase_end(opt.kinematics(), res.q_c2.q);
  if (!res.pass2.feasible) {
    res.infeasible = "pass 2 (w = " + std::to_string(problem.hint_weight_pass2) + ") " +
                     res.pass2.infeasible;
    return done();
  }
  res.feasible = true;
  return done();
}

}  // namespace decant::planner
