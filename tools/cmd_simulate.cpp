// `decant simulate SCENE [--trajectory CSV] --out DIR [--every K]` (tools/cmd_simulate.h):
// the planning loop's simulation pass (planner::simulate_pass) on the scene's liquid
// (io::scene_to_liquid) along a trajectory, frames to DIR.
#include "tools/cmd_simulate.h"

#include <spdlog/spdlog.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "io/atomic_file.h"
#include "io/memory_budget.h"
#include "io/plan_record_io.h"
#include "io/scene.h"
#include "io/scene_to_liquid.h"
#include "io/scene_to_problem.h"
#include "io/trajectory_io.h"
#include "io/vdb_frames.h"
#include "kernels/error.h"
#include "kernels/level_set_vdb.h"
#include "planner/planning_loop.h"
#include "tools/cli.h"
#include "tools/interrupt.h"
#include "tools/progress.h"

namespace decant::cli {
namespace fs = std::filesystem;
namespace {

io::Mat4 to_mat4(const kernels::Pose& p) {
  const Eigen::Matrix3d R = p.rotation.toRotationMatrix();
  return {R(0, 0), R(0, 1), R(0, 2), p.translation.x(), R(1, 0), R(1, 1), R(1, 2), p.translation.y(),
          R(2, 0), R(2, 1), R(2, 2), p.translation.z(), 0, 0, 0, 1};
}

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ",") + x;
  return s;
}

// The trajectory to simulate: the CSV checked against the scene (names, dt, rows), or q_1
// held still; cut to `steps` + 1 rows.
planner::Trajectory trajectory_for(const SimulateOptions& o, const planner::PouringProblem& problem) {
  const std::vector<std::string> names = problem.robot.dof_names();
  const double dt = problem.dt;
  int steps = o.steps;
  if (o.duration >= 0) {
    const double n = o.duration / dt;
    steps = static_cast<int>(std::lround(n));
    if (std::abs(n - steps) > 1e-6 * std::max(1.0, n))
      fail("simulate: --duration ", o.duration, " s is not a whole number of steps of the scene's dt ", dt, " s");
  }
  if (o.trajectory.empty()) {
    const int n = steps >= 0 ? steps : problem.steps() - 1;
    if (n < 1) fail("simulate: --steps/--duration must give at least one step, got ", n);
    return planner::Trajectory::constant(problem.q1, n * dt, dt, names);
  }
  planner::Trajectory t = io::read_trajectory_csv(o.trajectory);
  if (t.joint_names != names)
    fail(o.trajectory, ":1: the columns after 'time' must be the robot's movable joints in chain order (",
         join(names), "); found ", join(t.joint_names));
  if (std::abs(t.dt - dt) > 1e-6 * dt)
    fail(o.trajectory, ": time column: rows are ", t.dt, " s apart; expected the scene's /time/dt = ", dt, " s");
  t.dt = dt;  // exactly the fluid step (simulate_pass compares them to 1e-9)
  if (steps < 0) {
    if (t.steps() != problem.steps())
      fail(o.trajectory, ": ", t.steps(), " rows; expected the scene's N = /time/duration / /time/dt + 1 = ",
           problem.steps(), " (or give --steps / --duration to simulate a prefix)");
    steps = t.steps() - 1;
  }
  if (steps < 1) fail("simulate: --steps/--duration must give at least one step, got ", steps);
  if (t.steps() < steps + 1)
    fail(o.trajectory, ": ", t.steps(), " rows; ", steps, " steps need ", steps + 1);
  if (t.steps() > steps + 1) t.q = Eigen::MatrixXd(t.q.topRows(steps + 1));
  t.validate();
  return t;
}

// Per-step statistics over the pass (the frame sink sees every step, serially).
struct PassStats {
  int max_substeps = 0, max_pressure_iterations = 0;
  double max_pressure_residual = 0, max_speed = 0;
  std::size_t max_active_voxels = 0, stuck = 0;
  std::vector<double> step_seconds;
  void add(const engine::StepStats& s) {
    max_substeps = std::max(max_substeps, s.substeps);
    max_pressure_iterations = std::max(max_pressure_iterations, s.pressure_iterations);
    max_pressure_residual = std::max(max_pressure_residual, s.pressure_residual);
    max_speed = std::max(max_speed, s.max_speed);
    max_active_voxels = std::max(max_active_voxels, s.active_voxels);
    stuck += s.stuck_particles;
    step_seconds.push_back(s.seconds);
  }
  double median_seconds() const {
    if (step_seconds.empty()) return 0;
    std::vector<double> s = step_seconds;
    std::nth_element(s.begin(), s.begin() + static_cast<std::ptrdiff_t>(s.size() / 2), s.end());
    return s[s.size() / 2];
  }
};

// Writes one frame: particles, and with --surface the liquid surface and every solid's own
// level set (the engine's grid, shared) placed at its pose of this step.
class FrameWriter {
 public:
  FrameWriter(fs::path dir, const planner::LiquidSetup& liquid, bool surface)
      : dir_(std::move(dir)), liquid_(liquid), surface_(surface) {
    // Grid names must be unique and not reserved (io/vdb_frames.h).
    for (std::size_t s = 0; s < liquid.model->solids.size(); ++s) {
      std::string n = liquid.model->solids[s].name.empty() ? "solid" : liquid.model->solids[s].name;
      for (const char* r : {"liquid", "particle_count", "surface", "robot_spheres"})
        if (n == r) n += "_solid";
      if (std::find(names_.begin(), names_.end(), n) != names_.end()) n += "_" + std::to_string(s);
      names_.push_back(n);
    }
  }

  void write(int step, double time, const std::vector<kernels::Vec3f>& position,
             const std::vector<kernels::Vec3f>& velocity, const std::vector<std::uint32_t>& id,
             const std::vector<kernels::Pose>& solid_pose) {
    std::vector<io::Vec3f> pos(position.size()), vel(position.size());
    std::vector<std::int64_t> ids(position.size());
    for (std::size_t j = 0; j < pos.size(); ++j) {
      pos[j] = {position[j].x, position[j].y, position[j].z};
      vel[j] = velocity.empty() ? io::Vec3f{0, 0, 0} : io::Vec3f{velocity[j].x, velocity[j].y, velocity[j].z};
      ids[j] = id.empty() ? static_cast<std::int64_t>(j) : static_cast<std::int64_t>(id[j]);
    }
    std::vector<io::FrameSolid> solids;
    if (surface_) {
      const auto& model = *liquid_.model;
      for (std::size_t s = 0; s < model.solids.size(); ++s) {
        io::FrameSolid fs;
        fs.name = names_[s];
        fs.pose = to_mat4(solid_pose.at(s));
        fs.level_set = model.solids[s].level_set->impl().grid;
        solids.push_back(std::move(fs));
      }
    }
    io::FrameData fd;
    fd.step = step;
    fd.time = time;
    fd.particles = {pos, vel, ids};
    fd.solids = solids;
    io::FrameWriteOptions wo;
    wo.voxel_size = liquid_.model->voxel_size;
    wo.surface = surface_;
    io::write_frame(io::frame_path(dir_, step), fd, wo);
    ++count_;
  }
  int count() const { return count_; }

 private:
  fs::path dir_;
  const planner::LiquidSetup& liquid_;
  bool surface_;
  int count_ = 0;
  std::vector<std::string> names_;
};

}  // namespace

int run_simulate(const SimulateOptions& o) {
  if (o.every < 1) fail("simulate: --every must be at least 1, got ", o.every);
  const io::Scene scene = io::load_scene(o.scene);
  {
    // Refuse up front what would not fit in memory (issue 10), as `decant plan` does: the
    // pass runs the streamline analysis too (planner::simulate_pass).
    const double budget = o.memory_budget.empty() ? io::default_memory_budget_bytes()
                                                  : io::parse_memory_budget(o.memory_budget, "--memory-budget");
    const io::MemoryEstimate estimate = io::estimate_memory(scene, /*with_analysis=*/true);
    io::check_memory_budget(scene, estimate, budget,
                            o.memory_budget.empty()
                                ? "half of this machine's " + io::format_bytes(io::available_memory_bytes())
                                : "--memory-budget " + o.memory_budget);
    spdlog::info("simulate: memory estimate {} (budget {})", estimate.describe(), io::format_bytes(budget));
  }
  const planner::PouringProblem problem = io::scene_to_problem(scene);
  const planner::Trajectory q = trajectory_for(o, problem);  // bad input fails before the liquid is seeded
  const planner::LiquidSetup liquid = io::scene_to_liquid(scene);
  const int steps = q.steps() - 1;
  const fs::path dir(o.out);
  io::ensure_directory(dir);
  spdlog::info("simulate: {} — {} particles, voxel {} m, {} steps of {} s along {}", scene.file.string(),
               liquid.particles.size(), liquid.model->voxel_size, steps, q.dt,
               o.trajectory.empty() ? std::string("q_1 held still") : o.trajectory);

  planner::LoopOptions lo;
  lo.streamline.window = scene.planner.window;
  lo.streamline.epsilon = scene.planner.fit_epsilon;
  std::atomic<bool>& interrupted = install_interrupt_flag();
  lo.cancel = &interrupted;
  Progress progress(!o.quiet);
  progress.begin("simulate", std::max(1, steps));
  lo.progress = [&](const planner::PassProgress& p) { progress.update(p.done); };

  FrameWriter writer(dir, liquid, o.surface);
  PassStats stats;
  // Step 0: the liquid at rest in the source at q_1, as the pass places it.
  {
    const std::vector<kernels::Pose> poses = planner::container_poses(problem, q);
    std::vector<kernels::Vec3f> start(liquid.particles.size());
    for (std::size_t j = 0; j < start.size(); ++j) {
      const auto& p = liquid.particles[j];
      const Eigen::Vector3d w = poses.front().to_world(Eigen::Vector3d(p.x, p.y, p.z));
      start[j] = {float(w.x()), float(w.y()), float(w.z())};
    }
    std::vector<kernels::Pose> solid_pose;
    for (const auto& s : liquid.model->solids) solid_pose.push_back(s.poses.front());
    solid_pose.at(liquid.source_solid) = poses.front();
    writer.write(0, 0.0, start, {}, {}, solid_pose);
  }
  lo.on_frame = [&](int, const engine::Frame& f) {
    stats.add(f.stats);
    const int step = f.step + 1;
    if (step % o.every == 0 || step == steps) writer.write(step, f.time, f.position, f.velocity, f.id, f.solid_pose);
  };

  planner::PassResult pass;
  try {
    pass = planner::simulate_pass(problem, liquid, q, lo, nullptr, "simulate");
  } catch (const Cancelled& e) {
    progress.end();
    spdlog::warn("simulate: {} — {} frames are in {}", e.what(), writer.count(), dir.string());
    return 130;
  }
  progress.end();

  const int threads = static_cast<int>(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
  nlohmann::json summary = {
      {"schema", "decant.simulate/1"},
      {"scene", fs::absolute(scene.file).string()},
      {"trajectory", o.trajectory.empty() ? std::string("still") : fs::absolute(o.trajectory).string()},
      {"steps", steps},
      {"dt", q.dt},
      {"duration", q.duration()},
      {"particles", liquid.particles.size()},
      {"threads", threads},
      {"frames", {{"count", writer.count()}, {"every", o.every}, {"surface", o.surface}, {"dir", fs::absolute(dir).string()}}},
      {"outcome", io::outcome_to_json(pass.outcome)},
      {"faults", io::faults_to_json(pass.faults)},
      {"seconds", {{"simulate", pass.simulate_seconds}, {"analyse", pass.analyse_seconds}, {"cpu", pass.cpu_seconds}}},
      {"stats",
       {{"max_substeps", stats.max_substeps},
        {"max_pressure_iterations", stats.max_pressure_iterations},
        {"max_pressure_residual", stats.max_pressure_residual},
        {"max_active_voxels", stats.max_active_voxels},
        {"max_speed", stats.max_speed},
        {"stuck_particles", stats.stuck},
        {"median_step_seconds", stats.median_seconds()},
        {"valid_streamlines", pass.valid_streamlines}}}};
  io::write_text_atomically(dir / "simulate.json", summary.dump(1) + "\n");
  spdlog::info("simulate: in target {:.1f}%, in source {:.1f}%, spilled {:.1f}%; {} frames, {:.1f} s",
               100 * pass.outcome.in_target, 100 * pass.outcome.in_source, 100 * pass.outcome.spilled,
               writer.count(), pass.simulate_seconds);
  std::cout << summary.dump(2) << std::endl;
  return kExitOk;
}

void add_simulate_command(Cli& cli) {
  auto o = std::make_shared<SimulateOptions>();
  CLI::App* sub = cli.add(
      "simulate",
      "One simulation pass of a scene's liquid along a trajectory CSV (default: the start pose held "
      "still), writing OpenVDB frames every K steps and DIR/simulate.json",
      [o, &cli] {
        o->quiet = cli.globals().quiet;
        return run_simulate(*o);
      });
  sub->add_option("scene", o->scene, "Scene JSON file")->required()->check(CLI::ExistingFile);
  sub->add_option("--trajectory", o->trajectory,
                  "Trajectory CSV (time + one column per joint, as `decant plan` writes it)")
      ->check(CLI::ExistingFile);
  sub->add_option("--out", o->out, "Output directory")->required();
  sub->add_option("--every", o->every, "Write every K-th step's frame (default 10; step 0 and the last always)")
      ->check(CLI::Range(1, 1000000));
  auto* steps = sub->add_option("--steps", o->steps, "Simulate this many steps (default: the whole trajectory)")
                    ->check(CLI::Range(1, 100000000));
  sub->add_option("--duration", o->duration, "Simulate this many seconds (a whole number of the scene's dt)")
      ->check(CLI::PositiveNumber)
      ->excludes(steps);
  sub->add_flag("--surface", o->surface,
                "Also write the liquid surface level set and every solid's level set at its pose");
  sub->add_option("--memory-budget", o->memory_budget,
                  "Refuse a scene whose estimated memory exceeds this (8G, 500M, 40%; default: 50% of RAM)");
}

}  // namespace decant::cli
