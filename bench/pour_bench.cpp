// One simulation pass of a pouring scene, step by step: the paper's Table 2 "one
// simulation step" and "one pass" figures, and where the liquid is as the pass goes (the
// first thing to look at when a container leaks or a pour misses).
//
//   build/bench/decant_pour_bench SCENE [--trajectory CSV] [--steps N] [--every K]
//                                 [--spacing M] [--viscosity MU] [--threads T] [--where]
//                                 [--engine-only [--layers L] [--cfl C] [--viscosity-every-substep]
//                                                [--viscosity-tolerance TOL]]
//                                 [--fast V]
//
// Without --trajectory the two-pass initialization runs first and its Q_C2 is simulated.
// Every K steps one line: step, time, the container's tilt, particles in the source cavity / target cavity /
// elsewhere, substeps, active voxels, pressure unknowns and iterations, max speed, and the
// step's wall time. At the end: median and mean ms per step and the pass's wall time, and
// the medians over the steps after the first of each graph node's time, the active voxels,
// the liquid cells (pressure unknowns) and the substeps (where the time goes).
// --layers L (with --engine-only): the model's extrapolation_layers (a study knob).
// --cfl C (with --engine-only): the model's cfl, voxels per substep (a study knob).
// --viscosity-every-substep (with --engine-only): FluidModel::viscosity_once_per_step off,
// the viscous solve in every substep at its dt (the engine before fae57e2, bitwise).
// --viscosity-tolerance TOL (with --engine-only): the model's viscosity_tolerance, the
// viscous PCG's relative residual (a study knob; without it the model's default).
// --where --fast V: the fastest particle of every step whose max speed exceeds V m/s (4).
// --viscosity overrides the scene's /liquid/viscosity (Pa s). --engine-only runs the
// simulator alone (no streamline analysis beside it) and adds each step's process CPU
// time, which is the figure to compare on a loaded machine (wall time there measures the
// other users as much as this program).
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <chrono>
#include <ctime>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <cstdint>
#include <exception>
#include <string>
#include <vector>

#include "io/scene.h"
#include "io/scene_to_liquid.h"
#include "io/scene_to_problem.h"
#include "io/trajectory_io.h"
#include "engine/fluid_state.h"
#include "engine/state_hash.h"
#include "kernels/level_set.h"
#include "kernels/solids.h"
#include "planner/initialization.h"
#include "planner/planning_loop.h"

using namespace decant;

namespace {

double process_cpu() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

template <class F>
double median_of(const std::vector<engine::StepStats>& history, F get) {
  std::vector<double> v;
  for (std::size_t i = 1; i < history.size(); ++i) v.push_back(static_cast<double>(get(history[i])));
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

void print_medians(const std::vector<engine::StepStats>& history) {
  // Medians over the steps after the first (the first allocates every buffer).
  auto median = [&](auto get) { return median_of(history, get); };
  std::printf("medians: active voxels %.0f, liquid cells %.0f (ratio %.1f), substeps %.0f, pressure it %.0f, viscosity it %.0f\n",
              median([](const engine::StepStats& s) { return s.active_voxels; }),
              median([](const engine::StepStats& s) { return s.liquid_cells; }),
              median([](const engine::StepStats& s) {
                return static_cast<double>(s.active_voxels) / static_cast<double>(std::max<std::size_t>(1, s.liquid_cells));
              }),
              median([](const engine::StepStats& s) { return s.substeps; }),
              median([](const engine::StepStats& s) { return s.pressure_iterations; }),
              median([](const engine::StepStats& s) { return s.viscosity_iterations; }));
  std::printf("node ms (median per step):");
  for (int k = 0; k < engine::kNodeCount; ++k)
    std::printf(" %s %.2f%s", engine::node_name(static_cast<engine::Node>(k)),
                1e3 * median([k](const engine::StepStats& s) { return s.node_seconds[static_cast<std::size_t>(k)]; }),
                k + 1 < engine::kNodeCount ? "," : "\n");
  // Totals: where the pass's wall time goes (the pour's split steps weigh in fully here,
  // while the medians above describe a typical unsplit step).
  std::printf("node s (total over the steps):");
  for (int k = 0; k < engine::kNodeCount; ++k) {
    double total = 0;
    for (const engine::StepStats& s : history) total += s.node_seconds[static_cast<std::size_t>(k)];
    std::printf(" %s %.2f%s", engine::node_name(static_cast<engine::Node>(k)), total,
                k + 1 < engine::kNodeCount ? "," : "\n");
  }
}

// The pass without the planner's analysis: the simulator alone, as simulate_pass sets it
// up (the source follows T_Od(q_i), the liquid starts at q_1).
int run_engine_only(const planner::PouringProblem& problem, const planner::LiquidSetup& liquid,
                    const planner::Trajectory& q, int every, int layers, double cfl, bool every_substep,
                    double viscosity_tolerance) {
  const std::vector<kernels::Pose> poses = planner::container_poses(problem, q);
  auto model = std::make_shared<engine::FluidModel>(*liquid.model);
  if (layers > 0) model->extrapolation_layers = layers;
  if (cfl > 0) model->cfl = cfl;
  if (every_substep) model->viscosity_once_per_step = false;
  if (viscosity_tolerance > 0) model->viscosity_tolerance = viscosity_tolerance;
  model->solids[liquid.source_solid].poses = poses;
  std::vector<kernels::Vec3f> start(liquid.particles.size());
  for (std::size_t j = 0; j < start.size(); ++j) {
    const auto& p = liquid.particles[j];
    const Eigen::Vector3d w = poses[0].to_world(Eigen::Vector3d(p.x, p.y, p.z));
    start[j] = {static_cast<float>(w.x()), static_cast<float>(w.y()), static_cast<float>(w.z())};
  }
  {  // Seeded particles inside a solid (push-out sends them to the nearer side)
    kernels::SolidSet set;
    for (const engine::SolidModel& sm : model->solids) {
      kernels::RigidMotion m;
      m.begin = m.end = sm.poses.front();
      m.dt = model->step_dt;
      set.solids.push_back(kernels::SolidInstance::make(*sm.level_set, m, 0.0));
    }
    int inside = 0;
    for (std::size_t j = 0; j < start.size(); ++j) {
      const Eigen::Vector3d w(start[j].x, start[j].y, start[j].z);
      const kernels::SolidSample smp = kernels::sample_solids(set, w, false);
      if (smp.phi < 0.1 * model->voxel_size) {
        ++inside;
        const auto& p = liquid.particles[j];
        if (inside <= 12)
          std::printf("seeded #%zu within 0.1 voxel of solid %d: phi %.4f m, container frame (%.4f %.4f %.4f) r %.4f\n", j,
                      smp.solid, smp.phi, p.x, p.y, p.z, std::hypot(p.x, p.y));
      }
    }
    std::printf("seeded particles within 0.1 voxel of a solid: %d\n", inside);
  }
  engine::Simulator sim(model, engine::make_state(*model, start));
  std::printf("%6s %4s %6s %8s %8s %5s %5s %7s %7s %5s %8s %8s\n", "step", "sub", "blocks", "active", "cells", "p_it", "v_it",
              "vmax", "vcfl", "cfl", "ms", "cpu_ms");
  std::vector<double> ms, cpu;
  const double w0 = process_cpu();
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i + 1 < q.steps(); ++i) {
    const double c0 = process_cpu();
    const engine::StepStats& st = sim.step();
    cpu.push_back(1e3 * (process_cpu() - c0));
    ms.push_back(1e3 * st.seconds);
    if ((i + 1) % every == 0)
      std::printf("%6d %4d %6zu %8zu %8zu %5d %5d %7.3f %7.3f %5.2f %8.2f %8.2f\n", i + 1, st.substeps, st.blocks,
                  st.active_voxels, st.liquid_cells, st.pressure_iterations, st.viscosity_iterations, st.max_speed,
                  st.cfl_speed, st.max_cfl, ms.back(), cpu.back());
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu_total = process_cpu() - w0;
  auto med = [](std::vector<double> v) {
    if (v.size() > 1) v.erase(v.begin());
    std::sort(v.begin(), v.end());
    return v.empty() ? 0.0 : v[v.size() / 2];
  };
  std::printf("engine pass: %d steps in %.1f s wall, %.1f s CPU (busy cores %.2f); ms/step median %.2f, CPU ms/step median %.2f\n",
              q.steps() - 1, wall, cpu_total, cpu_total / std::max(1e-9, wall), med(ms), med(cpu));
  print_medians(sim.state().history);
  // The CFL split over the pass: substeps, and what advection did against the limit.
  long substeps = 0, split_steps = 0;
  std::size_t overruns = 0;
  double max_cfl = 0;
  for (const engine::StepStats& s : sim.state().history) {
    substeps += s.substeps;
    split_steps += s.substeps > 1 ? 1 : 0;
    overruns += s.cfl_overruns;
    max_cfl = std::max(max_cfl, s.max_cfl);
  }
  std::printf("cfl: %ld substeps in %zu steps (%ld steps split), max cfl %.2f voxels, %zu overruns (particle-substeps > %.1f)\n",
              substeps, sim.state().history.size(), split_steps, max_cfl, overruns, model->cfl);
  {  // Where the liquid ended (the planner's classification of the last state)
    const planner::Outcome o =
        planner::classify_outcome(liquid, sim.state().position, sim.state().solid_pose.at(liquid.source_solid));
    std::printf("outcome: target %.4f source %.4f spilled %.4f\n", o.in_target, o.in_source, o.spilled);
  }
  // The particles' bits at the end (engine/state_hash.h): two builds that claim
  // bitwise-equal kernels must print the same hash.
  std::printf("state hash %s after %zu steps\n",
              engine::state_hash_hex(engine::particle_state_hash(sim.state().position, sim.state().velocity)).c_str(),
              sim.state().history.size());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s SCENE [--trajectory CSV] [--steps N] [--every K] [--spacing M] [--threads T] [--where]\n",
                 argv[0]);
    return 2;
  }
  std::string scene_file = argv[1], trajectory;
  int steps = -1, every = 50, threads = 2, layers = 0;
  double cfl = 0, viscosity_tolerance = 0;
  bool every_substep = false;
  double spacing = 0, viscosity = -1, fast = 4.0;
  bool where = false, engine_only = false;
  for (int i = 2; i < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--where" || a == "--engine-only" || a == "--viscosity-every-substep") {
      (a == "--where" ? where : a == "--engine-only" ? engine_only : every_substep) = true;
      --i;
      continue;
    }
    if (i + 1 >= argc) {
      std::fprintf(stderr, "%s needs a value\n", a.c_str());
      return 2;
    }
    if (a == "--trajectory") trajectory = argv[i + 1];
    else if (a == "--steps") steps = std::atoi(argv[i + 1]);
    else if (a == "--every") every = std::max(1, std::atoi(argv[i + 1]));
    else if (a == "--spacing") spacing = std::atof(argv[i + 1]);
    else if (a == "--threads") threads = std::atoi(argv[i + 1]);
    else if (a == "--viscosity") viscosity = std::atof(argv[i + 1]);
    else if (a == "--fast") fast = std::atof(argv[i + 1]);
    else if (a == "--layers") layers = std::atoi(argv[i + 1]);
    else if (a == "--cfl") cfl = std::atof(argv[i + 1]);
    else if (a == "--viscosity-tolerance") viscosity_tolerance = std::atof(argv[i + 1]);
    else {
      std::fprintf(stderr, "unknown option %s\n", a.c_str());
      return 2;
    }
  }
  try {
    tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(threads));
    io::Scene scene = io::load_scene(scene_file);
    if (spacing > 0) scene.liquid.particle_spacing = spacing;
    if (viscosity >= 0) scene.liquid.viscosity = viscosity;
    const planner::PouringProblem problem = io::scene_to_problem(scene);
    const planner::LiquidSetup liquid = io::scene_to_liquid(scene);
    planner::Trajectory q;
    if (!trajectory.empty()) {
      q = io::read_trajectory_csv(trajectory);
    } else {
      const planner::InitializationResult init = planner::initialize(problem);
      std::printf("initialization: %.2f s, feasible %d %s\n", init.seconds, init.feasible, init.infeasible.c_str());
      q = init.q_c2.steps() > 0 ? init.q_c2 : init.q_c1;
    }
    if (steps > 0 && steps + 1 < q.steps()) q.q.conservativeResize(steps + 1, Eigen::NoChange);
    std::printf("particles %zu, voxel %.4f m, viscosity %g Pa s, steps %d, threads %d\n", liquid.particles.size(),
                liquid.model->voxel_size, liquid.model->viscosity, q.steps() - 1, threads);
    std::printf("%6s %6s %6s %7s %7s %7s %4s %8s %8s %5s %7s %8s\n", "step", "t", "tilt", "source", "target", "else", "sub",
                "active", "cells", "p_it", "vmax", "ms");
    std::vector<double> ms;
    std::vector<engine::StepStats> history;
    if (engine_only) return run_engine_only(problem, liquid, q, every, layers, cfl, every_substep, viscosity_tolerance);
    planner::LoopOptions options;
    options.on_frame = [&](int, const engine::Frame& f) {
      ms.push_back(1e3 * f.stats.seconds);
      history.push_back(f.stats);
      if (where && f.stats.max_speed > fast) {  // the fastest particle, when something runs away
        std::size_t k = 0;
        for (std::size_t j = 0; j < f.velocity.size(); ++j)
          if (f.velocity[j].x * f.velocity[j].x + f.velocity[j].y * f.velocity[j].y + f.velocity[j].z * f.velocity[j].z >
              f.velocity[k].x * f.velocity[k].x + f.velocity[k].y * f.velocity[k].y + f.velocity[k].z * f.velocity[k].z)
            k = j;
        const auto& p = f.position[k];
        const auto& v = f.velocity[k];
        const Eigen::Vector3d w(p.x, p.y, p.z);
        const Eigen::Vector3d xs = f.solid_pose.at(liquid.source_solid).to_local(w), xt = liquid.target_pose.to_local(w);
        std::printf("       step %d fastest #%zu at (%.3f %.3f %.3f) v (%.1f %.1f %.1f); source frame (%.3f %.3f %.3f), target frame (%.3f %.3f %.3f)\n",
                    f.step + 1, k, p.x, p.y, p.z, v.x, v.y, v.z, xs.x(), xs.y(), xs.z(), xt.x(), xt.y(), xt.z());
      }
      if ((f.step + 1) % every != 0) return;
      const planner::Outcome o = planner::classify_outcome(liquid, f.position, f.solid_pose.at(liquid.source_solid));
      // Tilt: the container axis's angle from straight up (90° horizontal, > 90° opening down).
      const Eigen::Vector3d axis = f.solid_pose.at(liquid.source_solid).rotation * Eigen::Vector3d::UnitZ();
      const double tilt = std::acos(std::clamp(axis.z(), -1.0, 1.0)) * 180.0 / M_PI;
      std::printf("%6d %6.2f %6.1f %7.3f %7.3f %7.3f %4d %8zu %8zu %5d %7.3f %8.2f\n", f.step + 1, f.time, tilt,
                  o.in_source, o.in_target, o.spilled, f.stats.substeps, f.stats.active_voxels, f.stats.liquid_cells,
                  f.stats.pressure_iterations, f.stats.max_speed, 1e3 * f.stats.seconds);
      if (where) {  // the spilled particles in the source's frame: inside its box? how high?
        const kernels::Pose pose = f.solid_pose.at(liquid.source_solid);
        kernels::LevelSet::Sampler cav(*liquid.source_cavity), tgt(*liquid.target_cavity);
        int n = 0, in_box = 0;
        std::vector<double> zs, rs;
        for (const auto& p : f.position) {
          const Eigen::Vector3d w(p.x, p.y, p.z), x = pose.to_local(w);
          if (cav.value(x) < 0 || tgt.value(liquid.target_pose.to_local(w)) < 0) continue;
          ++n;
          zs.push_back(x.z());
          rs.push_back(std::hypot(x.x(), x.y()));
          if (x.z() > -0.01 && x.z() < 0.3 && rs.back() < 0.06) ++in_box;
        }
        if (n) {
          std::sort(zs.begin(), zs.end());
          std::sort(rs.begin(), rs.end());
          std::printf("       spilled %d: %d near the source; local z min %.3f median %.3f max %.3f; r median %.3f max %.3f\n", n,
                      in_box, zs.front(), zs[zs.size() / 2], zs.back(), rs[rs.size() / 2], rs.back());
        }
      }
      std::fflush(stdout);
    };
    const planner::PassResult r = planner::simulate_pass(problem, liquid, q, options, nullptr, "pour");
    std::vector<double> sorted = ms;
    std::sort(sorted.begin(), sorted.end());
    double mean = 0;
    for (double v : ms) mean += v;
    mean /= std::max<std::size_t>(1, ms.size());
    std::printf("pass: %d steps in %.1f s (busy cores %.2f); ms/step median %.2f mean %.2f; "
                "outcome target %.3f source %.3f spilled %.3f; valid streamlines %zu\n",
                r.steps, r.simulate_seconds, r.cpu_seconds / std::max(1e-9, r.simulate_seconds),
                sorted.empty() ? 0.0 : sorted[sorted.size() / 2], mean, r.outcome.in_target, r.outcome.in_source,
                r.outcome.spilled, r.valid_streamlines);
    print_medians(history);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
