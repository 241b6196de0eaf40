#include "planner/planning_loop.h"
#include "planner/energies/trust_region.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <chrono>
#include <cmath>
#include <mutex>

#include "engine/simulator.h"
#include <spdlog/spdlog.h>
#include <spdlog/fmt/fmt.h>

#include "kernels/error.h"
#include "kernels/process_time.h"
#include "planner/acceptance.h"
#include "planner/energies/guidance.h"

namespace decant::planner {
namespace {

using Clock = std::chrono::steady_clock;

// A non-owning view of an energy: the accepted iterate's c_guide* serves every
// iteration that starts from it (a rejected step is retried with the same streamlines).
class SharedEnergy final : public Energy {
 public:
  explicit SharedEnergy(std::shared_ptr<const Energy> e) : Energy(e->name()), e_(std::move(e)) {}
  double evaluate(const TrajectoryKinematics& kin, Eigen::MatrixXd* grad) const override {
    return e_->evaluate(kin, grad);
  }

 private:
  std::shared_ptr<const Energy> e_;
};

AcceptanceRule acceptance_rule(const LoopOptions& o) { return {o.trust_weight, o.accept_tolerance}; }

bool cancel_requested(const LoopOptions& o) {
  return (o.cancel && o.cancel->load()) || (o.cancel_requested && o.cancel_requested());
}

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

using kernels::process_cpu_seconds;

// The decisions after refinement step `it` has been simulated — accepted or not
// (acceptance.h), and whether the loop stops there — made the same way in the loop and
// when --resume replays a recorded step. Fills it.accept_bar, accepted, outcome_change.
StopReason decide_step(const AcceptanceRule& rule, const StopRule& stop, AcceptedIterate& acc, LoopIteration& it) {
  it.accept_bar = acceptance_bar(rule, acc);
  const double start_in = acc.in_target, in = it.pass.outcome.in_target;
  it.accepted = it.solve.feasible && accept_step(rule, acc, it.k, it.trajectory, in);
  it.outcome_change = in - start_in;
  return refinement_stop(stop, it.delta_q, it.accepted, start_in, in);
}

}  // namespace

const LoopIteration* best_simulated_iteration(const std::vector<LoopIteration>& iterations) {
  const LoopIteration* best = nullptr;
  for (const LoopIteration& it : iterations)
    if (it.simulated && it.solve.feasible && (!best || it.pass.outcome.in_target > best->pass.outcome.in_target))
      best = &it;
  return best;
}

double trajectory_distance(const Trajectory& a, const Trajectory& b) {
  DECANT_CHECK(a.q.rows() == b.q.rows() && a.q.cols() == b.q.cols(), "trajectories differ in size: ",
               a.q.rows(), "x", a.q.cols(), " vs ", b.q.rows(), "x", b.q.cols());
  if (a.q.rows() == 0) return 0.0;
  return std::sqrt((a.q - b.q).squaredNorm() / static_cast<double>(a.q.rows()));
}

std::vector<kernels::Pose> container_poses(const PouringProblem& problem, const Trajectory& q) {
  const RobotModel& robot = problem.robot;
  std::vector<kernels::Pose> poses(static_cast<std::size_t>(q.steps()));
  tbb::parallel_for(tbb::blocked_range<int>(0, q.steps(), 64), [&](const tbb::blocked_range<int>& r) {
    RobotData data(robot);
    for (int i = r.begin(); i != r.end(); ++i) {
      forward_kinematics(robot, data, q.q.row(i).transpose());
      poses[static_cast<std::size_t>(i)] = kernels::Pose::from_isometry(data.link_pose[robot.tip_link] * problem.tip_T_container);
    }
  });
  return poses;
}

Outcome classify_outcome(const LiquidSetup& liquid, const std::vector<kernels::Vec3f>& positions,
                         const kernels::Pose& source_pose) {
  Outcome o;
  o.particles = positions.size();
  if (positions.empty()) return o;
  std::vector<std::uint8_t> where(positions.size(), 0);  // 0 spilled, 1 target, 2 source
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, positions.size(), 4096), [&](const auto& r) {
    std::optional<kernels::LevelSet::Sampler> target, source;
    if (liquid.target_cavity) target.emplace(*liquid.target_cavity);
    if (liquid.source_cavity) source.emplace(*liquid.source_cavity);
    for (std::size_t k = r.begin(); k != r.end(); ++k) {
      const Eigen::Vector3d x(positions[k].x, positions[k].y, positions[k].z);
      if (target && target->value(liquid.target_pose.to_local(x)) < 0)
        where[k] = 1;
      else if (source && source->value(source_pose.to_local(x)) < 0)
        where[k] = 2;
    }
  });
  std::size_t n[3] = {0, 0, 0};
  for (auto w : where) ++n[w];
  const double total = static_cast<double>(positions.size());
  o.spilled = n[0] / total;
  o.in_target = n[1] / total;
  o.in_source = n[2] / total;
  return o;
}

PassResult simulate_pass(const PouringProblem& problem, const LiquidSetup& liquid, const Trajectory& q,
                         const LoopOptions& options, GuidanceEnergy* guide, const std::string& label, int k) {
  DECANT_CHECK(liquid.model != nullptr, "planning loop: the liquid setup has no fluid model");
  DECANT_CHECK(liquid.source_solid < liquid.model->solids.size(), "planning loop: source solid ",
               liquid.source_solid, " but the fluid model has ", liquid.model->solids.size(), " solids");
  DECANT_CHECK(std::abs(liquid.model->step_dt - q.dt) <= 1e-9 * q.dt, "planning loop: fluid step ",
               liquid.model->step_dt, " s differs from the trajectory's dt ", q.dt, " s");
  DECANT_CHECK(!liquid.particles.empty(), "planning loop: no liquid particles to simulate");
  const auto t0 = Clock::now();
  const double cpu0 = process_cpu_seconds();

  // The pass's model: the source container follows T_Od(q_i), one pose per row.
  const std::vector<kernels::Pose> poses = container_poses(problem, q);
  auto model = std::make_shared<engine::FluidModel>(*liquid.model);
  model->solids[liquid.source_solid].poses = poses;

  // Liquid placed at q_1.
  const std::size_t L = liquid.particles.size();
  std::vector<kernels::Vec3f> start(L);
  for (std::size_t j = 0; j < L; ++j) {
    const auto& p = liquid.particles[j];
    const Eigen::Vector3d w = poses[0].to_world(Eigen::Vector3d(p.x, p.y, p.z));
    start[j] = {static_cast<float>(w.x()), static_cast<float>(w.y()), static_cast<float>(w.z())};
  }

  StreamlineParams sp = options.streamline;
  sp.dt = q.dt;
  sp.gravity = liquid.model->gravity;
  // Frames analysed 16 at a time, particle by particle (streamline_analysis.h: the same
  // flights; the analysis's state then goes through the caches once per 16 steps, not once
  // per step, beside the engine). Terms come up to 16 steps later; nothing waits for them.
  sp.batch = std::max(sp.batch, 16);
  StreamlineAnalyser analyser(sp, L);
  PassResult result;
  std::mutex analyse_mutex;  // guards analyse_seconds/early_terms against the caller's reads
  std::vector<Eigen::Vector3f> frame_pos(L);
  std::vector<std::int64_t> frame_ids(L);
  const std::size_t source = liquid.source_solid;
  auto consume = [&](int row, const std::vector<kernels::Vec3f>& pos, const std::vector<std::uint32_t>* ids,
                     const kernels::Pose& pose) {
    const auto a0 = Clock::now();
    for (std::size_t k = 0; k < L; ++k) {
      frame_pos[k] = Eigen::Vector3f(pos[k].x, pos[k].y, pos[k].z);
      frame_ids[k] = ids ? static_cast<std::int64_t>((*ids)[k]) : static_cast<std::int64_t>(k);
    }
    analyser.add_frame(row, frame_pos, frame_ids, pose.isometry());
    std::size_t added = 0;
    if (guide)
      for (std::size_t id : analyser.take_settled()) {
        guide->add_term(id, analyser.flight(id).start, analyser.curve_in_container(id));
        ++added;
      }
    std::lock_guard lock(analyse_mutex);
    result.early_terms += added;
    result.analyse_seconds += seconds_since(a0);
  };

  engine::Simulator sim(model, engine::make_state(*model, start));
  consume(0, start, nullptr, poses[0]);  // frame 0: the state at q_1
  sim.add_frame_sink([&](const engine::Frame& f) {
    consume(f.step + 1, f.position, &f.id, f.solid_pose.at(source));
    if (options.on_frame) options.on_frame(k, f);
  });
  const int steps = q.steps() - 1;
  for (int i = 0; i < steps; ++i) {
    if (cancel_requested(options)) {
      sim.flush();
      throw Cancelled("cancelled during " + label + " at step " + std::to_string(i));
    }
    const engine::StepStats& st = sim.step();
    result.max_pressure_iterations = std::max(result.max_pressure_iterations, st.pressure_iterations);
    result.faults.add(st);
    if (options.progress) options.progress({label, i + 1, steps});
  }
  sim.flush();
  result.steps = steps;
  analyser.flush();  // the last, partial batch

  // Particles that settled in the last batch, then those still in flight, get their terms.
  if (guide) {
    for (std::size_t id : analyser.take_settled()) {
      guide->add_term(id, analyser.flight(id).start, analyser.curve_in_container(id));
      ++result.early_terms;
    }
  }
  if (guide)
    for (std::size_t id = 0; id < L; ++id)
      if (analyser.flight(id).valid && analyser.flight(id).growing)
        guide->add_term(id, analyser.flight(id).start, analyser.curve_in_container(id));
  result.valid_streamlines = analyser.valid_count();
  result.analyser_bytes = analyser.memory_bytes();
  result.outcome = classify_outcome(liquid, sim.state().position, poses.back());
  result.simulate_seconds = seconds_since(t0);
  result.cpu_seconds = process_cpu_seconds() - cpu0;
  return result;
}

PlanResult plan(const PouringProblem& problem, const LiquidSetup& liquid, const LoopOptions& options,
                const std::function<void(const LoopIteration&)>& on_iteration,
                const std::vector<LoopIteration>* resume) {
  const auto t_start = Clock::now();
  PlanResult out;
  auto emit = [&](LoopIteration&& it) {
    out.iterations.push_back(std::move(it));
    if (on_iteration) on_iteration(out.iterations.back());
  };
  auto new_guide = [&options] { return std::make_shared<GuidanceEnergy>(options.guide_weight); };
  std::shared_ptr<GuidanceEnergy> guide = new_guide();  // the accepted iterate's streamlines
  // The optimizer polls the same flag as the simulation steps (between evaluations).
  const std::function<bool()> cancelled = [&options] { return cancel_requested(options); };
  const AcceptanceRule rule = acceptance_rule(options);
  const StopRule stop{options.stop_delta, options.stop_outcome};
  AcceptedIterate acc;
  int first_k = 3;

  if (resume && resume->size() >= 2) {
    // --- resume: the completed iterations are given; rebuild the streamlines of the last
    // trajectory by simulating it again (deterministic: the same terms as the first time).
    out.iterations = *resume;
    const LoopIteration& last = resume->back();
    // Replay the acceptance decisions (they depend only on the recorded outcomes).
    StopReason replayed = StopReason::kNone;
    for (LoopIteration& it : out.iterations)
      if (it.k == 2) {
        acc = accept_initialization(rule, it.trajectory, it.pass.outcome.in_target);
      } else if (it.k >= 3) {
        it.start_k = acc.k;
        it.trust_weight = acc.trust;
        replayed = decide_step(rule, stop, acc, it);
      }
    first_k = last.k + 1;
    out.final_outcome = last.pass.outcome;
    if (last.k >= 3 && replayed != StopReason::kNone) {
      out.converged = true;
      out.stop_reason = replayed;
      first_k = 3 + options.max_iterations;  // nothing left to do
    } else if (first_k < 3 + options.max_iterations) {
      simulate_pass(problem, liquid, acc.q, options, guide.get(),
                    "resume: simulate Q_C" + std::to_string(acc.k), acc.k);
    }
  } else {
    // --- iterations 1 and 2: the initialization (Algorithm 1, lines 1-2) --------------
    const auto t1 = Clock::now();
    const double cpu1 = process_cpu_seconds();
    if (options.progress) options.progress({"initialization (passes 1 and 2)", 0, 2});
    InitializationResult init = initialize(problem, cancelled);
    if (!init.reach_warning.empty()) spdlog::warn("plan: {}", init.reach_warning);
    const double init_seconds = seconds_since(t1);
    const Trajectory q0 = Trajectory::constant(problem.q1, problem.duration, problem.dt, problem.robot.dof_names());
    {
      LoopIteration it;
      it.k = 1;
      it.trajectory = init.q_c1;
      it.solve = init.pass1;
      it.energies = init.pass1.terms;
      it.delta_q = trajectory_distance(q0, init.q_c1);
      it.optimize_seconds = init.pass1.seconds;
      it.wall_seconds = init.pass1.seconds;
      it.busy_cores = init_seconds > 0 ? (process_cpu_seconds() - cpu1) / init_seconds : 0;
      emit(std::move(it));
    }
    if (!init.feasible) {
      out.feasible = false;
      out.stop_reason = StopReason::kInfeasible;
      out.infeasible = init.infeasible;
      out.final_trajectory = init.q_c1;
      out.seconds = seconds_since(t_start);
      return out;
    }
    // Iteration 2: Q_C2, then its simulation (whose streamlines feed iteration 3).
    LoopIteration it;
    it.k = 2;
    it.trajectory = init.q_c2;
    it.solve = init.pass2;
    it.energies = init.pass2.terms;
    it.delta_q = trajectory_distance(init.q_c1, init.q_c2);
    it.optimize_seconds = init.pass2.seconds;
    const auto tw = Clock::now();
    const double cpu = process_cpu_seconds();
    it.pass = simulate_pass(problem, liquid, init.q_c2, options, guide.get(), "iteration 2: simulate Q_C2", 2);
    it.simulated = true;
    it.wall_seconds = it.optimize_seconds + seconds_since(tw);
    it.busy_cores = (process_cpu_seconds() - cpu) / std::max(1e-9, seconds_since(tw));
    acc = accept_initialization(rule, init.q_c2, it.pass.outcome.in_target);
    emit(std::move(it));
  }

  // --- iterations k >= 3: optimize (1) with (3), then simulate --------------------------
  for (int k = first_k; k < 3 + options.max_iterations; ++k) {
    if (cancel_requested(options)) throw Cancelled("cancelled before iteration " + std::to_string(k));
    LoopIteration it;
    it.k = k;
    const auto tw = Clock::now();
    const double cpu = process_cpu_seconds();
    TrajectoryOptimizer opt(problem);
    opt.set_cancel(cancelled);
    add_initialization_energies(opt, problem, /*hint_weight=*/0.0);
    add_phase2_energies(opt, problem);
    opt.add_energy(std::make_unique<SharedEnergy>(guide));
    if (acc.trust > 0) opt.add_energy(std::make_unique<TrustRegionEnergy>(acc.q.q, acc.trust));
    if (options.progress) options.progress({"iteration " + std::to_string(k) + ": optimize", 0, 1});
    SolveOutcome solved = opt.solve(acc.q, "iteration " + std::to_string(k));
    it.optimize_seconds = seconds_since(tw);
    it.solve = solved.record;
    it.energies = solved.record.terms;
    it.trajectory = solved.trajectory;
    it.delta_q = trajectory_distance(acc.q, solved.trajectory);
    it.start_k = acc.k;
    it.trust_weight = acc.trust;
    std::shared_ptr<GuidanceEnergy> next_guide = new_guide();
    it.pass = simulate_pass(problem, liquid, it.trajectory, options, next_guide.get(),
                            "iteration " + std::to_string(k) + ": simulate", k);
    it.simulated = true;
    it.wall_seconds = seconds_since(tw);
    it.busy_cores = (process_cpu_seconds() - cpu) / std::max(1e-9, it.wall_seconds);
    const bool feasible = solved.record.feasible;
    const StopReason why = decide_step(rule, stop, acc, it);
    if (it.accepted) guide = std::move(next_guide);
    if (!it.accepted)
      spdlog::info("plan: iteration {} rejected ({:.2f}% in the target, below the bar of {:.2f}%: the best "
                   "accepted {:.2f}% less the tolerance); retrying from iteration {} with trust weight {}",
                   k, 100 * it.pass.outcome.in_target, 100 * it.accept_bar, 100 * acc.best, acc.k, acc.trust);
    emit(std::move(it));
    if (!feasible) {
      out.feasible = false;
      out.infeasible = out.iterations.back().solve.infeasible;
      out.stop_reason = StopReason::kInfeasible;
      break;
    }
    if (why != StopReason::kNone) {
      out.converged = true;
      out.stop_reason = why;
      spdlog::info("plan: converged at iteration {} ({})", k,
                   why == StopReason::kDeltaQ
                       ? fmt::format("ΔQ {:.3g} rad < stop_epsilon {:.3g}", out.iterations.back().delta_q, options.stop_delta)
                       : fmt::format("the accepted step moved the fraction in the target by {:+.2f}%, less than "
                                     "stop_outcome {:.2f}%", 100 * out.iterations.back().outcome_change,
                                     100 * options.stop_outcome));
      break;
    }
  }
  if (out.stop_reason == StopReason::kNone)  // the loop ran out of iterations
    out.stop_reason = StopReason::kMaxIterations;
  // The plan hands back the best trajectory it simulated (most liquid in the target), not
  // merely the last: c_guide*'s rigid-curve model can lead an iteration astray (it does not
  // see liquid that stops pouring), and a run must never return a pour worse than one it had.
  if (const LoopIteration* best = best_simulated_iteration(out.iterations)) {
    if (best != &out.iterations.back())
      spdlog::info("plan: the final trajectory is iteration {}'s ({:.2f}% in the target; the last iteration's {:.2f}%)",
                   best->k, 100 * best->pass.outcome.in_target, 100 * out.iterations.back().pass.outcome.in_target);
    out.final_trajectory = best->trajectory;
    out.final_outcome = best->pass.outcome;
    out.final_k = best->k;
  } else if (!out.iterations.empty()) {  // nothing feasible was simulated
    out.final_trajectory = out.iterations.back().trajectory;
    out.final_outcome = out.iterations.back().pass.outcome;
    out.final_k = out.iterations.back().k;
  }
  if (out.infeasible.empty()) out.feasible = true;
  out.seconds = seconds_since(t_start);
  return out;
}

}  // namespace decant::planner
