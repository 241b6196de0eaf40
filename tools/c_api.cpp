// The C API (tools/include/decant.h) over the C++ layers. Every entry point is wrapped in
// one catch (Embree's shape): nothing thrown crosses the boundary; the message goes to
// the context's last error and its log callback.
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <atomic>
#include <exception>
#include <filesystem>
#include <functional>
#include <memory>
#include <new>
#include <utility>
#include <string>
#include <vector>

#include "decant.h"
#include "engine/fluid_model.h"
#include "engine/faults.h"
#include "engine/fluid_state.h"
#include "engine/simulator.h"
#include "engine/version.h"
#include "io/memory_budget.h"
#include "io/plan_record_io.h"
#include "io/scene.h"
#include "io/scene_to_liquid.h"
#include "io/scene_to_problem.h"
#include "planner/planning_loop.h"
#include "kernels/error.h"
#include "kernels/level_set.h"
#include "kernels/seed.h"
#include "tools/c_api_internal.h"

using namespace decant;

// ---------------------------------------------------------------------------------------
// helpers

namespace decant::capi {

void log(decant_context* ctx, decant_log_level level, const std::string& msg) {
  if (ctx && ctx->log && level >= ctx->log_min) ctx->log(level, msg.c_str(), ctx->log_user);
}

bool wants(const decant_context* ctx, decant_log_level level) {
  return ctx && ctx->log && level >= ctx->log_min;
}

decant_status fail(decant_context* ctx, decant_status s, const std::string& msg) {
  if (ctx) {
    ctx->last_error = msg;
    log(ctx, DECANT_LOG_ERROR, msg);
  }
  return s;
}

}  // namespace decant::capi

using capi::guarded;

// ---------------------------------------------------------------------------------------
// version and status

extern "C" const char* decant_version(void) { return decant::version_string(); }
extern "C" int decant_api_version(void) { return DECANT_API_VERSION; }

extern "C" const char* decant_status_string(decant_status s) {
  switch (s) {
    case DECANT_OK: return "ok";
    case DECANT_ERROR_NULL_ARGUMENT: return "null argument";
    case DECANT_ERROR_INVALID_ARGUMENT: return "invalid argument";
    case DECANT_ERROR_BUFFER_TOO_SMALL: return "buffer too small";
    case DECANT_ERROR_INVALID_STATE: return "invalid state";
    case DECANT_ERROR_INPUT: return "bad input";
    case DECANT_ERROR_NUMERICAL: return "numerical failure";
    case DECANT_ERROR_CANCELLED: return "cancelled";
    case DECANT_ERROR_INFEASIBLE: return "infeasible";
    case DECANT_ERROR_INTERNAL: return "internal error";
  }
  return "unknown status";
}

// ---------------------------------------------------------------------------------------
// context

extern "C" decant_status decant_context_create(decant_context** out) {
  if (!out) return DECANT_ERROR_NULL_ARGUMENT;
  *out = nullptr;
  try {
    *out = new decant_context();
    return DECANT_OK;
  } catch (...) {
    return DECANT_ERROR_INTERNAL;
  }
}

extern "C" void decant_context_destroy(decant_context* ctx) { delete ctx; }

extern "C" const char* decant_last_error(const decant_context* ctx) {
  return ctx ? ctx->last_error.c_str() : "";
}

extern "C" decant_status decant_context_set_log(decant_context* ctx, decant_log_fn callback,
                                                decant_log_level min_level, void* user) {
  return guarded(ctx, [&] {
    // A C caller may pass any int (the C test passes 17): in C++ loading an enum object
    // outside its values' range is undefined (UBSan's enum check stopped the ASan run here),
    // so the bytes are read as the int they are and checked before becoming the enum.
    static_assert(sizeof(decant_log_level) == sizeof(int), "decant_log_level is an int in C");
    int level = 0;
    std::memcpy(&level, &min_level, sizeof level);
    if (level < DECANT_LOG_TRACE || level > DECANT_LOG_ERROR)
      return capi::fail(ctx, DECANT_ERROR_INVALID_ARGUMENT, "decant_context_set_log: level " +
                                                                std::to_string(level) + " is not a decant_log_level");
    ctx->log = callback;
    ctx->log_min = static_cast<decant_log_level>(level);
    ctx->log_user = user;
    return DECANT_OK;
  });
}

extern "C" decant_status decant_context_set_threads(decant_context* ctx, int threads) {
  return guarded(ctx, [&] {
    if (threads < 0 || threads > 4096)
      return capi::fail(ctx, DECANT_ERROR_INVALID_ARGUMENT,
                        "decant_context_set_threads: expected 0 (all cores) to 4096, got " + std::to_string(threads));
    ctx->threads = threads;
    ctx->arena.reset();
    if (threads > 0) ctx->arena = std::make_unique<tbb::task_arena>(threads);
    return DECANT_OK;
  });
}

extern "C" decant_status decant_context_set_memory_budget(decant_context* ctx, double bytes) {
  return guarded(ctx, [&] {
    if (!std::isfinite(bytes) || bytes < 0)
      return capi::fail(ctx, DECANT_ERROR_INVALID_ARGUMENT,
                        "decant_context_set_memory_budget: expected a finite number of bytes >= 0 (0: the default), got " +
                            std::to_string(bytes));
    ctx->memory_budget = bytes;
    return DECANT_OK;
  });
}

namespace {

// The context's budget and where it comes from (for the message).
std::pair<double, std::string> memory_budget_of(const decant_context* ctx) {
  if (ctx->memory_budget > 0)
    return {ctx->memory_budget, "decant_context_set_memory_budget " + io::format_bytes(ctx->memory_budget)};
  return {io::default_memory_budget_bytes(),
          "half of this machine's " + io::format_bytes(io::available_memory_bytes()) + " memory"};
}

// Throws decant::Error (-> DECANT_ERROR_INPUT) when the scene's run exceeds the budget.
void check_scene_budget(decant_context* ctx, const io::Scene& scene, bool with_analysis) {
  const auto [budget, source] = memory_budget_of(ctx);
  const io::MemoryEstimate e = io::estimate_memory(scene, with_analysis);
  io::check_memory_budget(scene.file.string(), e, budget, source,
                          e.driver + ": coarsen /liquid/particle_spacing, lower the fill, or raise the budget");
  if (capi::wants(ctx, DECANT_LOG_DEBUG))
    capi::log(ctx, DECANT_LOG_DEBUG, "memory estimate " + e.describe() + " (budget " + io::format_bytes(budget) + ")");
}

}  // namespace

// ---------------------------------------------------------------------------------------
// simulator

struct decant_simulator {
  decant_context* ctx = nullptr;
  std::unique_ptr<engine::Simulator> sim;
  bool stepped = false;
  engine::FaultTotals last_faults;   // the last step run (a failed one included)
  engine::FaultTotals total_faults;  // every step since creation (decant_simulator_faults)
};

extern "C" decant_status decant_box_params_default(decant_box_params* p) {
  if (!p) return DECANT_ERROR_NULL_ARGUMENT;
  *p = decant_box_params{};
  p->voxel_size = 0.04;
  p->step_dt = 0.01;
  p->viscosity = 0.001;
  p->density = 1000.0;
  p->flip_ratio = 0.97;
  for (int a = 0; a < 3; ++a) {
    p->domain_lo[a] = 0.0;
    p->domain_hi[a] = 1.0;
    p->liquid_lo[a] = 0.0;
    p->liquid_hi[a] = a == 2 ? 0.3 : 0.5;
  }
  return DECANT_OK;
}

namespace {

decant_status check_sim(decant_simulator* s) {
  if (!s) return DECANT_ERROR_NULL_ARGUMENT;
  if (!s->sim) return capi::fail(s->ctx, DECANT_ERROR_INVALID_STATE, "simulator was not created");
  return DECANT_OK;
}

template <class T, class Get>
decant_status copy_out(decant_simulator* s, T* out, std::size_t capacity, std::size_t per, const char* what, Get get) {
  if (auto st = check_sim(s); st != DECANT_OK) return st;
  return guarded(s->ctx, [&] {
    if (!out) return capi::fail(s->ctx, DECANT_ERROR_NULL_ARGUMENT, std::string(what) + ": buffer is NULL");
    const std::size_t n = s->sim->state().num_particles();
    if (capacity < n * per)
      return capi::fail(s->ctx, DECANT_ERROR_BUFFER_TOO_SMALL,
                        std::string(what) + ": buffer holds " + std::to_string(capacity) + " values, " +
                            std::to_string(n * per) + " needed (decant_simulator_particle_count)");
    get(s->sim->state(), out);
    return DECANT_OK;
  });
}

}  // namespace

extern "C" decant_status decant_simulator_create_box(decant_context* ctx, const decant_box_params* p,
                                                     decant_simulator** out) {
  if (!ctx) return DECANT_ERROR_NULL_ARGUMENT;
  if (!out || !p) return capi::fail(ctx, DECANT_ERROR_NULL_ARGUMENT, "decant_simulator_create_box: params and out must not be NULL");
  *out = nullptr;
  return guarded(ctx, [&] {
    auto model = std::make_shared<engine::FluidModel>();
    model->voxel_size = p->voxel_size;
    model->step_dt = p->step_dt;
    model->viscosity = p->viscosity;
    model->density = p->density;
    model->flip_ratio = p->flip_ratio;
    const Eigen::Vector3d dlo(p->domain_lo[0], p->domain_lo[1], p->domain_lo[2]);
    const Eigen::Vector3d dhi(p->domain_hi[0], p->domain_hi[1], p->domain_hi[2]);
    const Eigen::Vector3d llo(p->liquid_lo[0], p->liquid_lo[1], p->liquid_lo[2]);
    const Eigen::Vector3d lhi(p->liquid_hi[0], p->liquid_hi[1], p->liquid_hi[2]);
    if (!dlo.allFinite() || !dhi.allFinite() || !llo.allFinite() || !lhi.allFinite() ||
        (dhi - dlo).minCoeff() <= 0 || (lhi - llo).minCoeff() <= 0)
      return capi::fail(ctx, DECANT_ERROR_INVALID_ARGUMENT,
                        "decant_simulator_create_box: domain and liquid boxes must be finite with hi > lo");
    model->domain = Eigen::AlignedBox3d(dlo, dhi);
    model->validate();
    const Eigen::AlignedBox3d liquid(llo.cwiseMax(dlo), lhi.cwiseMin(dhi));
    {
      // Before seeding: a fine voxel in a big block would otherwise allocate until the
      // kernel's OOM killer ends the host process.
      const auto [budget, source] = memory_budget_of(ctx);
      const io::MemoryEstimate e = io::estimate_block_memory(liquid, model->voxel_size, "voxel_size");
      if (e.total_bytes() > budget)
        return capi::fail(ctx, DECANT_ERROR_INVALID_ARGUMENT,
                          "decant_simulator_create_box: voxel_size " + std::to_string(model->voxel_size) +
                              " m over the liquid block: the run would need " + e.describe() +
                              " (estimated before seeding); expected at most the memory budget of " +
                              io::format_bytes(budget) + " (" + source +
                              "): a coarser voxel_size, a smaller liquid block, or a larger budget");
    }
    auto pos = kernels::seed_particles(
        [&](const Eigen::Vector3d& x) { return kernels::sdf::box(x, liquid.min(), liquid.max()); }, liquid,
        model->voxel_size);
    if (pos.empty())
      return capi::fail(ctx, DECANT_ERROR_INVALID_ARGUMENT, "decant_simulator_create_box: the liquid box holds no particle");
    auto s = std::make_unique<decant_simulator>();
    s->ctx = ctx;
    auto state = engine::make_state(*model, std::move(pos));
    s->sim = std::make_unique<engine::Simulator>(model, std::move(state));
    *out = s.release();
    return DECANT_OK;
  });
}

extern "C" void decant_simulator_destroy(decant_simulator* s) { delete s; }

extern "C" decant_status decant_simulator_solid_count(decant_simulator* s, size_t* count) {
  if (auto st = check_sim(s); st != DECANT_OK) return st;
  if (!count) return capi::fail(s->ctx, DECANT_ERROR_NULL_ARGUMENT, "decant_simulator_solid_count: count is NULL");
  *count = s->sim->model().solids.size();
  return DECANT_OK;
}

extern "C" decant_status decant_simulator_set_solid_pose(decant_simulator* s, size_t index, const double pose[16]) {
  if (auto st = check_sim(s); st != DECANT_OK) return st;
  return guarded(s->ctx, [&] {
    if (!pose) return capi::fail(s->ctx, DECANT_ERROR_NULL_ARGUMENT, "decant_simulator_set_solid_pose: pose is NULL");
    if (index >= s->sim->model().solids.size())
      return capi::fail(s->ctx, DECANT_ERROR_INVALID_ARGUMENT,
                        "decant_simulator_set_solid_pose: solid " + std::to_string(index) + " of " +
                            std::to_string(s->sim->model().solids.size()));
    Eigen::Matrix4d m;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) m(r, c) = pose[4 * r + c];
    const Eigen::Matrix3d R = m.topLeftCorner<3, 3>();
    if (!m.allFinite() || (R.transpose() * R - Eigen::Matrix3d::Identity()).norm() > 1e-6 ||
        R.determinant() < 0 || m.row(3) != Eigen::RowVector4d(0, 0, 0, 1))
      return capi::fail(s->ctx, DECANT_ERROR_INVALID_ARGUMENT,
                        "decant_simulator_set_solid_pose: pose must be a finite rigid transform (rotation "
                        "orthonormal to 1e-6, last row 0 0 0 1)");
    kernels::Pose p;
    p.rotation = Eigen::Quaterniond(R).normalized();
    p.translation = m.topRightCorner<3, 1>();
    s->sim->set_solid_pose(index, p);
    return DECANT_OK;
  });
}

extern "C" decant_status decant_simulator_step(decant_simulator* s, int steps) {
  if (auto st = check_sim(s); st != DECANT_OK) return st;
  return guarded(s->ctx, [&] {
    if (steps < 0) return capi::fail(s->ctx, DECANT_ERROR_INVALID_ARGUMENT, "decant_simulator_step: steps < 0");
    const double tolerance = s->sim->model().pressure_tolerance;
    capi::in_arena(s->ctx, [&] {
      for (int i = 0; i < steps; ++i) {
        const auto count = [&](const engine::StepStats& st) {
          s->last_faults = {};
          s->last_faults.add(st);
          s->total_faults.add(st);
        };
        const int attempted = s->sim->state().step;
        try {
          s->sim->step();
        } catch (...) {
          // A step that failed inside a kernel leaves its counts in the state (the NaN
          // that stopped it among them); one refused before it ran (a solid too fast)
          // leaves the previous step's there, which must not count twice.
          if (s->sim->state().stats.step == attempted) count(s->sim->state().stats);
          throw;
        }
        const engine::StepStats& st = s->sim->state().stats;
        count(st);
        if (capi::wants(s->ctx, DECANT_LOG_DEBUG)) {
          char line[320];
          std::snprintf(line, sizeof line,
                        "step %d: %d substeps, %d pressure iterations (residual %.3g%s), %zu active voxels, "
                        "max speed %.3g m/s, %.3f s",
                        s->sim->state().step, st.substeps, st.pressure_iterations, st.pressure_residual,
                        st.pressure_residual > tolerance ? ", above the tolerance" : "", st.active_voxels,
                        st.max_speed, st.seconds);
          capi::log(s->ctx, DECANT_LOG_DEBUG, line);
        }
      }
    });
    s->stepped = s->stepped || steps > 0;
    return DECANT_OK;
  });
}

extern "C" decant_status decant_simulator_particle_count(decant_simulator* s, size_t* count) {
  if (auto st = check_sim(s); st != DECANT_OK) return st;
  if (!count) return capi::fail(s->ctx, DECANT_ERROR_NULL_ARGUMENT, "decant_simulator_particle_count: count is NULL");
  *count = s->sim->state().num_particles();
  return DECANT_OK;
}

extern "C" decant_status decant_simulator_positions(decant_simulator* s, float* xyz, size_t capacity) {
  return copy_out(s, xyz, capacity, 3, "decant_simulator_positions", [](const engine::FluidState& st, float* o) {
    for (std::size_t j = 0; j < st.position.size(); ++j) {
      o[3 * j] = st.position[j].x;
      o[3 * j + 1] = st.position[j].y;
      o[3 * j + 2] = st.position[j].z;
    }
  });
}

extern "C" decant_status decant_simulator_velocities(decant_simulator* s, float* xyz, size_t capacity) {
  return copy_out(s, xyz, capacity, 3, "decant_simulator_velocities", [](const engine::FluidState& st, float* o) {
    for (std::size_t j = 0; j < st.velocity.size(); ++j) {
      o[3 * j] = st.velocity[j].x;
      o[3 * j + 1] = st.velocity[j].y;
      o[3 * j + 2] = st.velocity[j].z;
    }
  });
}

extern "C" decant_status decant_simulator_ids(decant_simulator* s, uint32_t* ids, size_t capacity) {
  return copy_out(s, ids, capacity, 1, "decant_simulator_ids", [](const engine::FluidState& st, uint32_t* o) {
    std::memcpy(o, st.id.data(), st.id.size() * sizeof(uint32_t));
  });
}

extern "C" decant_status decant_simulator_stats(decant_simulator* s, decant_step_stats* out) {
  if (auto st = check_sim(s); st != DECANT_OK) return st;
  if (!out) return capi::fail(s->ctx, DECANT_ERROR_NULL_ARGUMENT, "decant_simulator_stats: out is NULL");
  if (!s->stepped) return capi::fail(s->ctx, DECANT_ERROR_INVALID_STATE, "decant_simulator_stats: no step has run yet");
  const engine::FluidState& st = s->sim->state();
  *out = decant_step_stats{};
  out->step = st.step;
  out->time = st.time;
  out->substeps = st.stats.substeps;
  out->active_voxels = st.stats.active_voxels;
  out->pressure_iterations = st.stats.pressure_iterations;
  out->pressure_residual = st.stats.pressure_residual;
  out->max_speed = st.stats.max_speed;
  out->seconds = st.stats.seconds;
  return DECANT_OK;
}

namespace {

// decant_faults is size-versioned (decant.h): the smallest size accepted is API version 2's
// struct; fields beyond out->size would be left alone (none yet: version 2 is the first).
decant_status check_faults_size(decant_context* ctx, const decant_faults* out, const char* fn) {
  if (out->size < sizeof(decant_faults))
    return capi::fail(ctx, DECANT_ERROR_INVALID_ARGUMENT,
                      std::string(fn) + ": decant_faults.size is " + std::to_string(out->size) +
                          ", expected sizeof(decant_faults) = " + std::to_string(sizeof(decant_faults)) +
                          " (set it before the call)");
  return DECANT_OK;
}

void write_faults(const engine::FaultTotals& f, decant_faults* out) {
  decant_faults v{};
  v.size = sizeof v;
  v.steps = f.steps;
  v.non_finite = f.non_finite;
  v.pressure_unconverged = f.pressure_unconverged;
  v.pressure_unconverged_steps = f.pressure_unconverged_steps;
  v.cfl_overruns = f.cfl_overruns;
  v.max_cfl = f.max_cfl;
  v.escaped_particles = f.escaped_particles;
  v.first_escape_step = f.first_escape_step;
  std::memcpy(out, &v, sizeof v);
}

}  // namespace

extern "C" decant_status decant_simulator_faults(decant_simulator* s, decant_faults* last_step, decant_faults* total) {
  if (auto st = check_sim(s); st != DECANT_OK) return st;
  const char* fn = "decant_simulator_faults";
  if (!last_step && !total)
    return capi::fail(s->ctx, DECANT_ERROR_NULL_ARGUMENT, std::string(fn) + ": last_step and total are both NULL");
  if (last_step)
    if (auto st = check_faults_size(s->ctx, last_step, fn); st != DECANT_OK) return st;
  if (total)
    if (auto st = check_faults_size(s->ctx, total, fn); st != DECANT_OK) return st;
  if (s->total_faults.steps == 0)
    return capi::fail(s->ctx, DECANT_ERROR_INVALID_STATE, std::string(fn) + ": no step has run yet");
  if (last_step) write_faults(s->last_faults, last_step);
  if (total) write_faults(s->total_faults, total);
  s->ctx->last_error.clear();
  return DECANT_OK;
}

// ---------------------------------------------------------------------------------------
// scenes, the simulator of a scene, the planner


struct decant_scene {
  decant_context* ctx = nullptr;
  std::unique_ptr<io::Scene> scene;
};

struct decant_plan {
  decant_context* ctx = nullptr;
  planner::PlanResult result;
  std::string json;
  bool cancelled = false;
};

namespace {

decant_status make_scene(decant_context* ctx, decant_scene** out, const std::function<io::Scene()>& load) {
  return guarded(ctx, [&] {
    auto s = std::make_unique<decant_scene>();
    s->ctx = ctx;
    try {
      s->scene = std::make_unique<io::Scene>(load());
    } catch (const io::SceneError& e) {
      return capi::fail(ctx, DECANT_ERROR_INPUT, e.what());
    }
    if (capi::wants(ctx, DECANT_LOG_INFO)) {
      const io::Scene& sc = *s->scene;
      capi::log(ctx, DECANT_LOG_INFO,
                "scene: " + sc.file.string() + " ('" + sc.name + "'): " +
                    (sc.robot ? sc.robot->model.name + " with " + std::to_string(sc.robot->model.dof_names().size()) +
                                    " joints"
                              : std::string("no robot")) +
                    (sc.source ? ", source '" + sc.source->name + "'" : std::string()) +
                    (sc.target ? ", target '" + sc.target->name + "'" : std::string()));
    }
    *out = s.release();
    return DECANT_OK;
  });
}

}  // namespace

extern "C" decant_status decant_scene_load_file(decant_context* ctx, const char* path, decant_scene** out) {
  if (!ctx) return DECANT_ERROR_NULL_ARGUMENT;
  if (!path || !out) return capi::fail(ctx, DECANT_ERROR_NULL_ARGUMENT, "decant_scene_load_file: path and out must not be NULL");
  *out = nullptr;
  return make_scene(ctx, out, [&] { return io::load_scene(path); });
}

extern "C" decant_status decant_scene_load_json(decant_context* ctx, const char* json, const char* base_dir,
                                                decant_scene** out) {
  if (!ctx) return DECANT_ERROR_NULL_ARGUMENT;
  if (!json || !out) return capi::fail(ctx, DECANT_ERROR_NULL_ARGUMENT, "decant_scene_load_json: json and out must not be NULL");
  *out = nullptr;
  const std::filesystem::path base = base_dir ? std::filesystem::path(base_dir) : std::filesystem::current_path();
  return make_scene(ctx, out, [&] { return io::parse_scene(json, base / "<json string>"); });
}

extern "C" void decant_scene_destroy(decant_scene* scene) { delete scene; }

extern "C" decant_status decant_simulator_create(decant_context* ctx, const decant_scene* scene, decant_simulator** out) {
  if (!ctx) return DECANT_ERROR_NULL_ARGUMENT;
  if (!scene || !out) return capi::fail(ctx, DECANT_ERROR_NULL_ARGUMENT, "decant_simulator_create: scene and out must not be NULL");
  *out = nullptr;
  return guarded(ctx, [&] {
    check_scene_budget(ctx, *scene->scene, /*with_analysis=*/false);
    // The robot holds the source at its start configuration q_1.
    const planner::PouringProblem problem = io::scene_to_problem(*scene->scene);
    const planner::LiquidSetup liquid = io::scene_to_liquid(*scene->scene);
    planner::Trajectory still = planner::Trajectory::constant(problem.q1, 0.0, problem.dt, problem.robot.dof_names());
    const kernels::Pose pose = planner::container_poses(problem, still).front();
    auto model = std::make_shared<engine::FluidModel>(*liquid.model);
    model->solids[liquid.source_solid].poses = {pose};
    std::vector<kernels::Vec3f> pos(liquid.particles.size());
    for (std::size_t j = 0; j < pos.size(); ++j) {
      const auto& p = liquid.particles[j];
      const Eigen::Vector3d w = pose.to_world(Eigen::Vector3d(p.x, p.y, p.z));
      pos[j] = {float(w.x()), float(w.y()), float(w.z())};
    }
    auto s = std::make_unique<decant_simulator>();
    s->ctx = ctx;
    auto state = engine::make_state(*model, std::move(pos));
    s->sim = std::make_unique<engine::Simulator>(model, std::move(state));
    *out = s.release();
    return DECANT_OK;
  });
}

extern "C" decant_status decant_plan_options_default(decant_plan_options* o) {
  if (!o) return DECANT_ERROR_NULL_ARGUMENT;
  *o = decant_plan_options{};
  o->max_iterations = -1;
  return DECANT_OK;
}

extern "C" decant_status decant_plan_run(decant_context* ctx, const decant_scene* scene,
                                         const decant_plan_options* options, decant_plan** out) {
  if (!ctx) return DECANT_ERROR_NULL_ARGUMENT;
  if (!scene || !out) return capi::fail(ctx, DECANT_ERROR_NULL_ARGUMENT, "decant_plan_run: scene and out must not be NULL");
  *out = nullptr;
  decant_plan_options o;
  decant_plan_options_default(&o);
  if (options) o = *options;
  auto plan = std::make_unique<decant_plan>();
  plan->ctx = ctx;
  const decant_status st = guarded(ctx, [&] {
    // A flag set before the call: nothing is started.
    if (o.cancel && *o.cancel) {
      plan->cancelled = true;
      return capi::fail(ctx, DECANT_ERROR_CANCELLED, "decant_plan_run: the cancel flag was set before the run began");
    }
    const io::Scene& sc = *scene->scene;
    if (!o.init_only) check_scene_budget(ctx, sc, /*with_analysis=*/true);
    planner::PouringProblem problem = io::scene_to_problem(sc);
    planner::LoopOptions lo = io::loop_options_from_scene(sc);  // what `decant plan` runs
    lo.max_iterations = o.init_only ? 0 : (o.max_iterations >= 0 ? o.max_iterations : sc.planner.max_iterations);
    std::atomic<bool> cancel{false};
    lo.cancel = &cancel;
    const std::function<bool()> host_cancel = [&o] { return o.cancel && *o.cancel != 0; };
    lo.cancel_requested = host_cancel;  // polled by the optimizer between evaluations too
    std::string phase;
    lo.progress = [&](const planner::PassProgress& p) {
      if (o.cancel && *o.cancel) cancel.store(true);
      if (p.label != phase) {
        phase = p.label;
        capi::log(ctx, DECANT_LOG_DEBUG, "plan: " + p.label);
      }
      if (o.progress) o.progress(p.label.c_str(), p.done, p.total, o.user);
      if (o.cancel && *o.cancel) cancel.store(true);  // set by the callback itself: no step more
    };
    planner::PlanResult partial;  // what a cancelled run completed (planner::plan throws)
    auto on_iteration = [&](const planner::LoopIteration& it) {
      partial.iterations.push_back(it);
      partial.final_trajectory = it.trajectory;
      if (it.simulated) partial.final_outcome = it.pass.outcome;
      if (!capi::wants(ctx, DECANT_LOG_INFO)) return;
      char line[256];
      if (it.simulated)
        std::snprintf(line, sizeof line,
                      "plan: iteration %d: dQ = %.4g rad, in target %.1f%%, in source %.1f%%, spilled %.1f%%, %.1f s",
                      it.k, it.delta_q, 100 * it.pass.outcome.in_target, 100 * it.pass.outcome.in_source,
                      100 * it.pass.outcome.spilled, it.wall_seconds);
      else
        std::snprintf(line, sizeof line, "plan: iteration %d: dQ = %.4g rad, %.1f s", it.k, it.delta_q, it.wall_seconds);
      capi::log(ctx, DECANT_LOG_INFO, line);
    };
    capi::in_arena(ctx, [&] {
      if (o.init_only) {
        lo.progress({"initialization (passes 1 and 2)", 0, 2});
        planner::InitializationResult init = planner::initialize(problem, host_cancel);
        lo.progress({"initialization (passes 1 and 2)", 2, 2});
        if (!init.reach_warning.empty()) capi::log(ctx, DECANT_LOG_WARN, "plan: " + init.reach_warning);
        planner::LoopIteration a, b;
        a.k = 1;
        a.trajectory = init.q_c1;
        a.solve = init.pass1;
        a.energies = init.pass1.terms;
        plan->result.iterations.push_back(a);
        if (init.pass2_run) {
          b.k = 2;
          b.trajectory = init.q_c2;
          b.solve = init.pass2;
          b.energies = init.pass2.terms;
          plan->result.iterations.push_back(b);
        }
        plan->result.feasible = init.feasible;
        plan->result.infeasible = init.infeasible;
        plan->result.final_trajectory = init.pass2_run ? init.q_c2 : init.q_c1;
      } else {
        const planner::LiquidSetup liquid = io::scene_to_liquid(sc);
        try {
          capi::log(ctx, DECANT_LOG_INFO,
                    "plan: " + std::to_string(liquid.particles.size()) + " particles, voxel " +
                        std::to_string(liquid.model->voxel_size) + " m, N = " + std::to_string(problem.steps()) +
                        ", D = " + std::to_string(problem.dofs()));
          plan->result = planner::plan(problem, liquid, lo, on_iteration);
        } catch (const Cancelled&) {
          plan->cancelled = true;
          partial.feasible = !partial.iterations.empty() && partial.iterations.back().solve.feasible;
          plan->result = std::move(partial);
          throw;
        }
      }
    });
    plan->json = io::plan_to_json(plan->result).dump(1);
    if (!plan->result.feasible)
      return capi::fail(ctx, DECANT_ERROR_INFEASIBLE, "infeasible: " + plan->result.infeasible);
    return DECANT_OK;
  });
  if (st == DECANT_OK || st == DECANT_ERROR_INFEASIBLE || st == DECANT_ERROR_CANCELLED) {
    if (plan->json.empty()) plan->json = io::plan_to_json(plan->result).dump(1);
    *out = plan.release();
  }
  return st;
}

extern "C" void decant_plan_destroy(decant_plan* plan) { delete plan; }

namespace {
decant_status check_plan(decant_plan* p, const void* arg, const char* fn) {
  if (!p) return DECANT_ERROR_NULL_ARGUMENT;
  if (!arg) return capi::fail(p->ctx, DECANT_ERROR_NULL_ARGUMENT, std::string(fn) + ": output pointer is NULL");
  return DECANT_OK;
}
}  // namespace

extern "C" decant_status decant_plan_trajectory_size(decant_plan* p, size_t* rows, size_t* dofs, double* dt) {
  if (auto s = check_plan(p, rows && dofs && dt ? rows : nullptr, "decant_plan_trajectory_size"); s != DECANT_OK) return s;
  const auto& t = p->result.final_trajectory;
  *rows = static_cast<size_t>(t.steps());
  *dofs = static_cast<size_t>(t.dofs());
  *dt = t.dt;
  return DECANT_OK;
}

extern "C" decant_status decant_plan_trajectory(decant_plan* p, double* q, size_t capacity) {
  if (auto s = check_plan(p, q, "decant_plan_trajectory"); s != DECANT_OK) return s;
  const auto& t = p->result.final_trajectory;
  const size_t need = static_cast<size_t>(t.steps()) * static_cast<size_t>(t.dofs());
  if (capacity < need)
    return capi::fail(p->ctx, DECANT_ERROR_BUFFER_TOO_SMALL, "decant_plan_trajectory: buffer holds " +
                                                                 std::to_string(capacity) + " values, " +
                                                                 std::to_string(need) + " needed");
  for (int i = 0; i < t.steps(); ++i)
    for (int d = 0; d < t.dofs(); ++d) q[static_cast<size_t>(i) * t.dofs() + d] = t.q(i, d);
  return DECANT_OK;
}

extern "C" decant_status decant_plan_joint_name(decant_plan* p, size_t dof, const char** name) {
  if (auto s = check_plan(p, name, "decant_plan_joint_name"); s != DECANT_OK) return s;
  const auto& names = p->result.final_trajectory.joint_names;
  if (dof >= names.size())
    return capi::fail(p->ctx, DECANT_ERROR_INVALID_ARGUMENT,
                      "decant_plan_joint_name: joint " + std::to_string(dof) + " of " + std::to_string(names.size()));
  *name = names[dof].c_str();
  return DECANT_OK;
}

extern "C" decant_status decant_plan_iteration_count(decant_plan* p, size_t* count) {
  if (auto s = check_plan(p, count, "decant_plan_iteration_count"); s != DECANT_OK) return s;
  *count = p->result.iterations.size();
  return DECANT_OK;
}

static void fill_outcome(const planner::Outcome& o, decant_outcome* out) {
  out->in_target = o.in_target;
  out->in_source = o.in_source;
  out->spilled = o.spilled;
  out->particles = o.particles;
}

extern "C" decant_status decant_plan_iteration(decant_plan* p, size_t index, decant_iteration* out) {
  if (auto s = check_plan(p, out, "decant_plan_iteration"); s != DECANT_OK) return s;
  if (index >= p->result.iterations.size())
    return capi::fail(p->ctx, DECANT_ERROR_INVALID_ARGUMENT, "decant_plan_iteration: index " + std::to_string(index) +
                                                                 " of " + std::to_string(p->result.iterations.size()));
  const planner::LoopIteration& it = p->result.iterations[index];
  *out = decant_iteration{};
  out->k = it.k;
  out->delta_q = it.delta_q;
  out->simulated = it.simulated ? 1 : 0;
  fill_outcome(it.pass.outcome, &out->outcome);
  out->seconds_simulate = it.pass.simulate_seconds;
  out->seconds_analyse = it.pass.analyse_seconds;
  out->seconds_optimize = it.optimize_seconds;
  out->seconds_wall = it.wall_seconds;
  out->busy_cores = it.busy_cores;
  for (const auto& t : it.energies) out->energy_total += t.value;
  out->feasible = it.solve.feasible ? 1 : 0;
  return DECANT_OK;
}

extern "C" decant_status decant_plan_iteration_faults(decant_plan* p, size_t index, decant_faults* out) {
  if (auto s = check_plan(p, out, "decant_plan_iteration_faults"); s != DECANT_OK) return s;
  if (auto s = check_faults_size(p->ctx, out, "decant_plan_iteration_faults"); s != DECANT_OK) return s;
  if (index >= p->result.iterations.size())
    return capi::fail(p->ctx, DECANT_ERROR_INVALID_ARGUMENT, "decant_plan_iteration_faults: index " +
                                                                 std::to_string(index) + " of " +
                                                                 std::to_string(p->result.iterations.size()));
  const planner::LoopIteration& it = p->result.iterations[index];
  if (!it.simulated)
    return capi::fail(p->ctx, DECANT_ERROR_INVALID_STATE, "decant_plan_iteration_faults: iteration " +
                                                              std::to_string(it.k) + " was not simulated");
  write_faults(it.pass.faults, out);
  p->ctx->last_error.clear();
  return DECANT_OK;
}

extern "C" decant_status decant_plan_outcome(decant_plan* p, decant_outcome* out) {
  if (auto s = check_plan(p, out, "decant_plan_outcome"); s != DECANT_OK) return s;
  if (p->result.iterations.empty() || !p->result.iterations.back().simulated)
    return capi::fail(p->ctx, DECANT_ERROR_INVALID_STATE, "decant_plan_outcome: no trajectory of this plan was simulated (init_only?)");
  fill_outcome(p->result.final_outcome, out);
  return DECANT_OK;
}

extern "C" decant_status decant_plan_record_json(decant_plan* p, const char** json) {
  if (auto s = check_plan(p, json, "decant_plan_record_json"); s != DECANT_OK) return s;
  *json = p->json.c_str();
  return DECANT_OK;
}
