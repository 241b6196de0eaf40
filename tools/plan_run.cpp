#include "tools/plan_run.h"

#include <spdlog/spdlog.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <optional>
#include <nlohmann/json.hpp>

#include "io/atomic_file.h"
#include "io/memory_budget.h"
#include "io/plan_record_io.h"
#include "io/plot.h"
#include "io/render.h"
#include "io/scene.h"
#include "io/scene_to_liquid.h"
#include "io/scene_to_problem.h"
#include "io/trajectory_io.h"
#include "io/vdb_frames.h"
#include "kernels/error.h"
#include "kernels/level_set_vdb.h"
#include "kernels/mesh_level_set.h"
#include "planner/planning_loop.h"
#include "tools/interrupt.h"
#include "tools/progress.h"

namespace decant::cli {
namespace fs = std::filesystem;
namespace {

std::string two_digits(int k) {
  char b[16];
  std::snprintf(b, sizeof b, "%02d", k);
  return b;
}

io::Mat4 to_mat4(const kernels::Pose& p) {
  const Eigen::Matrix3d R = p.rotation.toRotationMatrix();
  return {R(0, 0), R(0, 1), R(0, 2), p.translation.x(), R(1, 0), R(1, 1), R(1, 2), p.translation.y(),
          R(2, 0), R(2, 1), R(2, 2), p.translation.z(), 0, 0, 0, 1};
}

struct MeshArrays {  // a triangle mesh as the renderer's plain arrays
  std::vector<io::Vec3f> vertices;
  std::vector<io::Triangle> triangles;
  explicit MeshArrays(const kernels::TriangleMesh& m) {
    for (const auto& v : m.vertices) vertices.push_back({float(v.x()), float(v.y()), float(v.z())});
    for (const auto& t : m.triangles) triangles.push_back({t[0], t[1], t[2]});
  }
};

// What a filmstrip needs of one moment of a pass.
struct Snapshot {
  double time = 0;
  std::vector<io::Vec3f> position;
  std::vector<float> speed;
  kernels::Pose source_pose;
};

void write_plots(const fs::path& dir, const planner::PlanResult& r) {
  io::Plot outcome;
  outcome.title = "Where the liquid ends, per iteration";
  outcome.x = io::PlotAxis("iteration k");
  outcome.y = io::PlotAxis("fraction of particles", false, 0.0, 1.0);
  std::vector<double> k, tgt, src, spill;
  for (const auto& it : r.iterations)
    if (it.simulated) {
      k.push_back(it.k);
      tgt.push_back(it.pass.outcome.in_target);
      src.push_back(it.pass.outcome.in_source);
      spill.push_back(it.pass.outcome.spilled);
    }
  if (!k.empty()) {
    outcome.series = {{"in target", k, tgt}, {"in source", k, src}, {"spilled", k, spill}};
    outcome.legend = io::LegendPlace::top_left;
    io::write_plot_png(dir / "outcome.png", outcome);
  }
  io::Plot energies;
  energies.title = "Energy terms per iteration";
  energies.x = io::PlotAxis("iteration k");
  energies.y = io::PlotAxis("energy", true);
  std::map<std::string, std::pair<std::vector<double>, std::vector<double>>> terms;
  for (const auto& it : r.iterations)
    for (const auto& t : it.energies)
      if (t.value > 0 && std::isfinite(t.value)) {
        terms[t.name].first.push_back(it.k);
        terms[t.name].second.push_back(t.value);
      }
  for (auto& [name, xy] : terms) energies.series.push_back({name, xy.first, xy.second});
  if (!energies.series.empty()) io::write_plot_png(dir / "energies.png", energies);
}

// Temporaries of atomic writes (io/atomic_file.h: NAME.tmp.PID) that a killed run left in
// `dir` or its frame folders: never a result, removed before a resumed run writes again.
void remove_stale_temporaries(const fs::path& dir) {
  std::error_code ec;
  std::vector<fs::path> stale;
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::recursive_directory_iterator();
       it.increment(ec))
    if (it->is_regular_file(ec) && it->path().filename().string().find(".tmp.") != std::string::npos)
      stale.push_back(it->path());
  for (const fs::path& p : stale) {
    spdlog::info("plan --resume: removing {} (left by an interrupted write)", p.string());
    fs::remove(p, ec);
  }
}

}  // namespace

int run_full_plan(const FullPlanOptions& options) {
  FullPlanOptions o = options;
  const fs::path dir(o.out);
  std::vector<nlohmann::json> resumed_json;
  std::vector<planner::LoopIteration> resumed;
  std::string scene_file = o.scene;
  std::optional<double> recorded_tolerance;  // the interrupted run's acceptance tolerance
  std::optional<double> recorded_stop_outcome, recorded_stop_delta;  // and its stopping tests
  if (o.resume) {
    std::ifstream in(dir / "plan.json");
    if (!in) fail("plan --resume: ", (dir / "plan.json").string(), " cannot be read (no run to resume there)");
    nlohmann::json j;
    try {
      in >> j;
    } catch (const nlohmann::json::exception& e) {
      fail("plan --resume: ", (dir / "plan.json").string(), " is not valid JSON: ", e.what());
    }
    if (scene_file.empty()) scene_file = j.value("scene", std::string());
    // The options of the interrupted run, unless given again: an uninterrupted run's
    // result needs the same iteration count (and frames) as the run that was stopped.
    if (const auto opt = j.find("options"); opt != j.end() && opt->is_object()) {
      if (o.max_iterations < 0 && opt->contains("max_iterations") && (*opt)["max_iterations"].is_number_integer())
        o.max_iterations = (*opt)["max_iterations"].get<int>();
      if (opt->contains("frames") && (*opt)["frames"].is_boolean()) o.frames = o.frames && (*opt)["frames"].get<bool>();
      const auto number = [&opt](const char* key) -> std::optional<double> {
        if (opt->contains(key) && (*opt)[key].is_number()) return (*opt)[key].get<double>();
        return std::nullopt;
      };
      recorded_tolerance = number("accept_tolerance");
      recorded_stop_outcome = number("stop_outcome");
      recorded_stop_delta = number("stop_epsilon");
    }
    remove_stale_temporaries(dir);
    try {
      for (const auto& e : j.at("iterations")) {
        planner::LoopIteration it = io::iteration_from_json(e);
        const fs::path csv = dir / ("trajectory_k" + two_digits(it.k) + ".csv");
        if (!fs::exists(csv)) break;  // record without its trajectory: redo from there
        it.trajectory = io::read_trajectory_csv(csv);
        resumed.push_back(std::move(it));
        resumed_json.push_back(e);
      }
    } catch (const nlohmann::json::exception& e) {
      fail("plan --resume: ", (dir / "plan.json").string(), ": /iterations: ", e.what(),
           "; expected the record of decant plan (schema decant.plan/1)");
    }
    if (resumed.size() < 2) {
      spdlog::warn("plan --resume: fewer than two completed iterations in {}; starting over", dir.string());
      resumed.clear();
      resumed_json.clear();
    }
  }
  if (scene_file.empty()) fail("plan: no scene file given");
  const io::Scene scene = io::load_scene(scene_file);
  {
    // Refuse up front what would not fit in memory (issue 10), before anything is seeded.
    const double budget = o.memory_budget.empty() ? io::default_memory_budget_bytes()
                                                  : io::parse_memory_budget(o.memory_budget, "--memory-budget");
    const io::MemoryEstimate estimate = io::estimate_memory(scene, /*with_analysis=*/true);
    io::check_memory_budget(scene, estimate, budget,
                            o.memory_budget.empty() ? "half of this machine's " +
                                                          io::format_bytes(io::available_memory_bytes())
                                                    : "--memory-budget " + o.memory_budget);
    spdlog::info("plan: memory estimate {} (budget {})", estimate.describe(), io::format_bytes(budget));
  }
  planner::PouringProblem problem = io::scene_to_problem(scene);
  const planner::LiquidSetup liquid = io::scene_to_liquid(scene);
  if (!resumed.empty() && resumed.back().trajectory.steps() != problem.steps())
    fail("plan --resume: the trajectories in ", dir.string(), " have ", resumed.back().trajectory.steps(),
         " rows but the scene gives N = ", problem.steps());

  planner::LoopOptions lo = loop_options_from_scene(scene);
  if (o.max_iterations >= 0) lo.max_iterations = o.max_iterations;
  // A resumed run replays the recorded acceptance decisions and stopping tests with the
  // values they were made with, even if the scene's have been edited since (the decisions
  // would differ): the resumed run accepts and stops where the uninterrupted one would.
  const auto keep_recorded = [](const char* field, const std::optional<double>& recorded, double& value) {
    if (!recorded || *recorded == value) return;
    spdlog::warn("plan --resume: the run was started with /planner/{} {}; the scene now says {}; continuing with {}",
                 field, *recorded, value, *recorded);
    value = *recorded;
  };
  keep_recorded("accept_tolerance", recorded_tolerance, lo.accept_tolerance);
  keep_recorded("stop_outcome", recorded_stop_outcome, lo.stop_outcome);
  keep_recorded("stop_epsilon", recorded_stop_delta, lo.stop_delta);
  std::atomic<bool>& interrupted = install_interrupt_flag();
  lo.cancel = &interrupted;
  Progress progress(!o.quiet);
  std::string phase;
  lo.progress = [&](const planner::PassProgress& p) {
    if (p.label != phase) {
      phase = p.label;
      progress.begin(p.label, std::max(1L, p.total));
    }
    progress.update(p.done);
  };

  io::ensure_directory(dir);
  spdlog::info("plan: {} — {} particles, voxel {} m, N = {}, D = {}", scene.file.string(), liquid.particles.size(),
               liquid.model->voxel_size, problem.steps(), problem.dofs());

  // Solids drawn in pictures and written into frames (level sets made once).
  MeshArrays source_mesh(scene.source->surface), target_mesh(scene.target->surface);
  kernels::TriangleMesh obstacles_world;
  for (const auto& b : scene.boxes) {
    kernels::TriangleMesh box;
    const Eigen::Vector3d h = 0.5 * b.size;
    for (int c = 0; c < 8; ++c)
      box.vertices.push_back(b.pose * Eigen::Vector3d(c & 1 ? h.x() : -h.x(), c & 2 ? h.y() : -h.y(), c & 4 ? h.z() : -h.z()));
    const int f[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                          {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
    for (auto& t : f) box.triangles.push_back({t[0], t[1], t[2]});
    obstacles_world.append(box);
  }
  MeshArrays obstacle_mesh(obstacles_world);
  const bool write_frames = o.frames && scene.outputs.frames;
  const int every = std::max(1, scene.outputs.frame_every);

  // Frames and filmstrip snapshots, from the analyser's node (serial).
  std::mutex snap_mutex;
  std::map<int, std::vector<Snapshot>> snapshots;
  const int N = problem.steps();
  auto wanted_snapshot = [&](int row) {
    for (int s = 0; s < 6; ++s)
      if (row == (s * (N - 1)) / 5) return true;
    return false;
  };
  lo.on_frame = [&](int k, const engine::Frame& f) {
    const int row = f.step + 1;
    const bool frame_out = write_frames && row % every == 0;
    const bool snap = wanted_snapshot(row);
    if (!frame_out && !snap) return;
    std::vector<io::Vec3f> pos(f.position.size()), vel(f.velocity.size());
    std::vector<std::int64_t> ids(f.id.size());
    for (std::size_t j = 0; j < pos.size(); ++j) {
      pos[j] = {f.position[j].x, f.position[j].y, f.position[j].z};
      vel[j] = {f.velocity[j].x, f.velocity[j].y, f.velocity[j].z};
      ids[j] = f.id[j];
    }
    if (frame_out) {
      const fs::path fdir = dir / "frames" / ("k" + two_digits(k));
      io::ensure_directory(fdir);
      std::vector<io::FrameSolid> solids(2);
      solids[0].name = "source";
      solids[0].vertices = source_mesh.vertices;
      solids[0].triangles = source_mesh.triangles;
      solids[0].pose = to_mat4(f.solid_pose.at(liquid.source_solid));
      solids[1].name = "target";
      solids[1].vertices = target_mesh.vertices;
      solids[1].triangles = target_mesh.triangles;
      solids[1].pose = to_mat4(liquid.target_pose);
      io::FrameData fd;
      fd.step = row;
      fd.time = f.time;
      fd.particles = {pos, vel, ids};
      fd.solids = solids;
      io::FrameWriteOptions wo;
      wo.voxel_size = liquid.model->voxel_size;
      io::write_frame(io::frame_path(fdir, row), fd, wo);
    }
    if (snap) {
      Snapshot s;
      s.time = f.time;
      s.position = pos;
      s.speed.resize(vel.size());
      for (std::size_t j = 0; j < vel.size(); ++j)
        s.speed[j] = std::sqrt(vel[j][0] * vel[j][0] + vel[j][1] * vel[j][1] + vel[j][2] * vel[j][2]);
      s.source_pose = f.solid_pose.at(liquid.source_solid);
      std::lock_guard lock(snap_mutex);
      snapshots[k].push_back(std::move(s));
    }
  };

  auto filmstrip = [&](int k) {
    std::vector<Snapshot> shots;
    {
      std::lock_guard lock(snap_mutex);
      shots = std::move(snapshots[k]);
      snapshots.erase(k);
    }
    if (shots.empty()) return;
    float vmax = 0.5f;
    for (const auto& s : shots)
      for (float v : s.speed) vmax = std::max(vmax, v);
    std::vector<io::Image> images;
    std::vector<std::string> captions;
    std::optional<io::Camera> camera;
    for (const auto& s : shots) {
      io::RenderScene rs;
      rs.particles = s.position;
      rs.speed = s.speed;
      rs.particle_radius = static_cast<float>(0.5 * liquid.model->voxel_size);
      rs.meshes.push_back({source_mesh.vertices, source_mesh.triangles, to_mat4(s.source_pose)});
      rs.meshes.push_back({target_mesh.vertices, target_mesh.triangles, to_mat4(liquid.target_pose)});
      rs.meshes.push_back({obstacle_mesh.vertices, obstacle_mesh.triangles, io::kIdentityPose, {190, 170, 150, 255}, 0.15f});
      io::RenderOptions ro;
      ro.width = 480;
      ro.height = 400;
      ro.speed_max = vmax;
      ro.colour_bar = false;
      if (!camera) {
        // One camera for the whole strip: fitted to the containers, not the table.
        io::RenderScene fit = rs;
        fit.meshes.pop_back();
        std::vector<io::Vec3d> pts;
        std::vector<double> radii;
        io::camera_points(fit, pts, radii);
        camera = io::fit_camera(pts, radii, double(ro.width) / ro.height);
      }
      ro.camera = camera;
      images.push_back(io::render_scene(rs, ro));
      captions.push_back(io::time_caption(s.time));
    }
    const io::Image legend = io::colour_bar(vmax, 400);
    io::write_png(dir / ("filmstrip_k" + two_digits(k) + ".png"), io::filmstrip(images, captions, 3, &legend));
  };

  planner::PlanResult partial;
  auto write_record = [&](const planner::PlanResult& r) {
    nlohmann::json j = io::plan_to_json(r);
    for (std::size_t i = 0; i < resumed_json.size() && i < j["iterations"].size(); ++i)
      j["iterations"][i] = resumed_json[i];  // keep the full records of resumed iterations
    j["scene"] = fs::absolute(scene.file).string();
    j["options"] = {{"max_iterations", lo.max_iterations}, {"frames", o.frames},
                    {"trust_weight", lo.trust_weight}, {"accept_tolerance", lo.accept_tolerance},
                    {"stop_epsilon", lo.stop_delta}, {"stop_outcome", lo.stop_outcome}};
    io::write_text_atomically(dir / "plan.json", j.dump(1) + "\n");
  };
  partial.iterations = resumed;
  auto on_iteration = [&](const planner::LoopIteration& it) {
    progress.end();
    phase.clear();
    io::write_trajectory_csv(dir / ("trajectory_k" + two_digits(it.k) + ".csv"), it.trajectory);
    partial.iterations.push_back(it);
    if (it.simulated) partial.final_outcome = it.pass.outcome;
    write_record(partial);
    filmstrip(it.k);
    spdlog::info("plan: iteration {}: ΔQ = {:.4g} rad{}", it.k, it.delta_q,
                 it.simulated ? fmt::format(", in target {:.1f}%, in source {:.1f}%, spilled {:.1f}%, "
                                            "{:.1f} s wall, {:.2f} busy cores",
                                            100 * it.pass.outcome.in_target, 100 * it.pass.outcome.in_source,
                                            100 * it.pass.outcome.spilled, it.wall_seconds, it.busy_cores)
                              : std::string());
  };

  planner::PlanResult result;
  try {
    result = planner::plan(problem, liquid, lo, on_iteration, resumed.empty() ? nullptr : &resumed);
  } catch (const Cancelled& e) {
    progress.end();
    spdlog::warn("plan: {} — {} completed iterations are in {}; continue with `decant plan --resume {}`",
                 e.what(), partial.iterations.size(), dir.string(), dir.string());
    std::cout << nlohmann::json{{"scene", scene.file.string()}, {"interrupted", true},
                                {"completed_iterations", partial.iterations.size()}, {"out", dir.string()}}
                     .dump(2)
              << std::endl;
    return 130;
  }
  progress.end();
  write_record(result);
  write_plots(dir, result);
  if (result.feasible) {
    io::write_trajectory_csv(dir / "trajectory.csv", result.final_trajectory);
    io::write_trajectory_json(dir / "trajectory.json", result.final_trajectory);
  } else {
    spdlog::error("plan: infeasible: {}", result.infeasible);
  }
  nlohmann::json summary = {{"scene", scene.file.string()},
                            {"feasible", result.feasible},
                            {"infeasible", result.infeasible},
                            {"converged", result.converged},
                            {"stop_reason", planner::stop_reason_name(result.stop_reason)},
                            {"iterations", result.iterations.size()},
                            {"seconds", result.seconds},
                            {"final", io::outcome_to_json(result.final_outcome)},
                            {"out", dir.string()}};
  std::cout << summary.dump(2) << std::endl;
  return result.feasible ? 0 : 1;
}

}  // namespace decant::cli
