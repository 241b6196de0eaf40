/* The C API from C99 (not C++).
 *
 *   decant_c_api_test                 misuse of every function of decant.h (null handles,
 *                                     null out-pointers, small buffers, calls in the wrong
 *                                     order) and a small dam break from raw parameters;
 *   decant_c_api_test SCENE REFDIR    the same scene through the API and through the CLI
 *                                     (REFDIR: tests/tools/cli_reference.sh's output): a
 *                                     simulation and a plan, compared.
 * Exits non-zero on any failed check. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "decant.h"

static int failed = 0, passed = 0;
#define CHECK(cond)                                                              \
  do {                                                                           \
    if (cond) {                                                                  \
      ++passed;                                                                  \
    } else {                                                                     \
      ++failed;                                                                  \
      fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #cond);   \
    }                                                                            \
  } while (0)

typedef struct log_counts {
  int level[5];
  char last_info[512];
} log_counts;
static void on_log(decant_log_level level, const char* message, void* user) {
  log_counts* c = (log_counts*)user;
  if (level >= DECANT_LOG_TRACE && level <= DECANT_LOG_ERROR) ++c->level[level];
  if (level == DECANT_LOG_INFO) {
    strncpy(c->last_info, message, sizeof c->last_info - 1);
    c->last_info[sizeof c->last_info - 1] = '\0';
  }
}

/* Sets the cancel flag from the progress callback after the third step of the first
 * simulation pass, and counts the steps reported after that. */
typedef struct cancel_state {
  volatile int flag;
  long set_at, steps_after;
  char label[128];
} cancel_state;
static void cancel_on_progress(const char* label, long done, long total, void* user) {
  cancel_state* c = (cancel_state*)user;
  (void)total;
  if (!strstr(label, "simulate")) return;
  if (c->flag) {
    ++c->steps_after;
  } else if (done >= 3) {
    c->flag = 1;
    c->set_at = done;
    strncpy(c->label, label, sizeof c->label - 1);
  }
}

/* Sets the cancel flag in the first progress call (the initialization's, before the
 * optimizer runs). */
static void cancel_at_initialization(const char* label, long done, long total, void* user) {
  cancel_state* c = (cancel_state*)user;
  (void)total;
  if (!c->flag && strstr(label, "initialization") && done == 0) {
    c->flag = 1;
    strncpy(c->label, label, sizeof c->label - 1);
  }
}

/* ---- misuse of every function, and the box simulator ----------------------------------- */

/* A simulation-only scene (a block of liquid, no robot): valid, but the scene simulator
 * and the planner need a robot holding a source container. */
static const char* kNoRobot =
    "{\"name\": \"no robot\", \"liquid\": {\"boxes\": [{\"size\": [0.1, 0.1, 0.1], "
    "\"pose\": {\"xyz\": [0, 0, 0.1]}}]}}";

static void test_version_and_context(void) {
  decant_context* ctx = (decant_context*)&failed; /* must be overwritten */
  log_counts logs;
  memset(&logs, 0, sizeof logs);
  CHECK(strlen(decant_version()) >= 5);
  CHECK(decant_api_version() == DECANT_API_VERSION);
  CHECK(strcmp(decant_status_string(DECANT_ERROR_BUFFER_TOO_SMALL), "buffer too small") == 0);
  CHECK(strcmp(decant_status_string((decant_status)99), "unknown status") == 0);
  CHECK(strcmp(decant_last_error(NULL), "") == 0);
  CHECK(decant_context_create(NULL) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_context_set_log(NULL, on_log, DECANT_LOG_INFO, &logs) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_context_set_threads(NULL, 1) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_context_set_memory_budget(NULL, 1e9) == DECANT_ERROR_NULL_ARGUMENT);
  decant_context_destroy(NULL); /* accepted */

  CHECK(decant_context_create(&ctx) == DECANT_OK && ctx != NULL);
  CHECK(strcmp(decant_last_error(ctx), "") == 0);
  CHECK(decant_context_set_log(ctx, on_log, DECANT_LOG_WARN, &logs) == DECANT_OK);
  CHECK(decant_context_set_log(ctx, on_log, (decant_log_level)17, &logs) == DECANT_ERROR_INVALID_ARGUMENT);
  CHECK(strstr(decant_last_error(ctx), "level") != NULL);
  CHECK(logs.level[DECANT_LOG_ERROR] == 1); /* the failure reached the (still set) callback */
  CHECK(decant_context_set_log(ctx, on_log, (decant_log_level)-1, &logs) == DECANT_ERROR_INVALID_ARGUMENT);
  CHECK(decant_context_set_log(ctx, NULL, DECANT_LOG_TRACE, NULL) == DECANT_OK); /* logging off */
  CHECK(decant_context_set_threads(ctx, -3) == DECANT_ERROR_INVALID_ARGUMENT);
  CHECK(decant_context_set_threads(ctx, 5000) == DECANT_ERROR_INVALID_ARGUMENT);
  CHECK(decant_context_set_threads(ctx, 2) == DECANT_OK);
  CHECK(strcmp(decant_last_error(ctx), "") == 0); /* success clears the message */
  CHECK(decant_context_set_threads(ctx, 0) == DECANT_OK);
  CHECK(decant_context_set_memory_budget(ctx, -1) == DECANT_ERROR_INVALID_ARGUMENT);
  CHECK(decant_context_set_memory_budget(ctx, NAN) == DECANT_ERROR_INVALID_ARGUMENT);
  CHECK(decant_context_set_memory_budget(ctx, INFINITY) == DECANT_ERROR_INVALID_ARGUMENT);
  CHECK(strstr(decant_last_error(ctx), "bytes") != NULL);
  CHECK(decant_context_set_memory_budget(ctx, 0) == DECANT_OK); /* the default */
  decant_context_destroy(ctx);
}

static void test_scene_misuse(decant_context* ctx) {
  decant_scene* scene = (decant_scene*)&failed;
  decant_simulator* sim = (decant_simulator*)&failed;
  decant_plan* plan = (decant_plan*)&failed;
  CHECK(decant_scene_load_file(NULL, "x.json", &scene) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_scene_load_file(ctx, NULL, &scene) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_scene_load_file(ctx, "x.json", NULL) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_scene_load_file(ctx, "/nonexistent/scene.json", &scene) == DECANT_ERROR_INPUT);
  CHECK(scene == NULL);
  CHECK(strstr(decant_last_error(ctx), "/nonexistent/scene.json") != NULL);
  CHECK(decant_scene_load_json(NULL, kNoRobot, NULL, &scene) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_scene_load_json(ctx, NULL, NULL, &scene) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_scene_load_json(ctx, kNoRobot, NULL, NULL) == DECANT_ERROR_NULL_ARGUMENT);
  scene = (decant_scene*)&failed;
  CHECK(decant_scene_load_json(ctx, "{\"name\": ", NULL, &scene) == DECANT_ERROR_INPUT); /* not JSON */
  CHECK(scene == NULL);
  CHECK(strlen(decant_last_error(ctx)) > 0);
  CHECK(decant_scene_load_json(ctx, "{\"gravity\": \"down\"}", "/tmp", &scene) == DECANT_ERROR_INPUT);
  CHECK(strstr(decant_last_error(ctx), "/gravity") != NULL); /* names the field */
  decant_scene_destroy(NULL); /* accepted */

  CHECK(decant_scene_load_json(ctx, kNoRobot, NULL, &scene) == DECANT_OK && scene != NULL);
  CHECK(decant_simulator_create(NULL, scene, &sim) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_create(ctx, NULL, &sim) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_create(ctx, scene, NULL) == DECANT_ERROR_NULL_ARGUMENT);
  sim = (decant_simulator*)&failed;
  CHECK(decant_simulator_create(ctx, scene, &sim) == DECANT_ERROR_INPUT); /* no robot, no source */
  CHECK(sim == NULL);
  CHECK(strstr(decant_last_error(ctx), "robot") != NULL);

  {
    decant_plan_options o;
    volatile int cancel = 1;
    CHECK(decant_plan_options_default(NULL) == DECANT_ERROR_NULL_ARGUMENT);
    CHECK(decant_plan_options_default(&o) == DECANT_OK);
    CHECK(o.init_only == 0 && o.max_iterations < 0 && o.cancel == NULL && o.progress == NULL);
    CHECK(decant_plan_run(NULL, scene, &o, &plan) == DECANT_ERROR_NULL_ARGUMENT);
    CHECK(decant_plan_run(ctx, NULL, &o, &plan) == DECANT_ERROR_NULL_ARGUMENT);
    CHECK(decant_plan_run(ctx, scene, &o, NULL) == DECANT_ERROR_NULL_ARGUMENT);
    plan = (decant_plan*)&failed;
    CHECK(decant_plan_run(ctx, scene, NULL, &plan) == DECANT_ERROR_INPUT); /* options nullable */
    CHECK(plan == NULL);
    CHECK(strstr(decant_last_error(ctx), "robot") != NULL);

    /* Cancelled before it began: returns at once, with an empty plan to read. */
    o.cancel = &cancel;
    CHECK(decant_plan_run(ctx, scene, &o, &plan) == DECANT_ERROR_CANCELLED);
    CHECK(plan != NULL);
    if (plan) {
      size_t count = 9, rows = 9, dofs = 9;
      double dt = -1, q = 0;
      decant_iteration it;
      decant_outcome out;
      const char* name = NULL;
      const char* json = NULL;
      CHECK(decant_plan_iteration_count(plan, &count) == DECANT_OK && count == 0);
      CHECK(decant_plan_trajectory_size(plan, &rows, &dofs, &dt) == DECANT_OK && rows == 0 && dofs == 0);
      CHECK(decant_plan_trajectory(plan, &q, 0) == DECANT_OK); /* 0 values needed */
      CHECK(decant_plan_joint_name(plan, 0, &name) == DECANT_ERROR_INVALID_ARGUMENT);
      CHECK(decant_plan_iteration(plan, 0, &it) == DECANT_ERROR_INVALID_ARGUMENT);
      CHECK(decant_plan_outcome(plan, &out) == DECANT_ERROR_INVALID_STATE); /* nothing simulated */
      CHECK(decant_plan_record_json(plan, &json) == DECANT_OK && strstr(json, "decant.plan/1") != NULL);
      decant_plan_destroy(plan);
    }
  }
  decant_scene_destroy(scene);
}

static void test_plan_null_handles(void) {
  size_t n = 0, rows = 0, dofs = 0;
  double dt = 0, q[4];
  const char* s = NULL;
  decant_iteration it;
  decant_outcome out;
  CHECK(decant_plan_trajectory_size(NULL, &rows, &dofs, &dt) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_plan_trajectory(NULL, q, 4) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_plan_joint_name(NULL, 0, &s) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_plan_iteration_count(NULL, &n) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_plan_iteration(NULL, 0, &it) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_plan_outcome(NULL, &out) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_plan_record_json(NULL, &s) == DECANT_ERROR_NULL_ARGUMENT);
  decant_plan_destroy(NULL); /* accepted */
}

static void test_simulator_null_handles(void) {
  size_t n = 0;
  float f[3];
  uint32_t id[1];
  decant_step_stats st;
  const double identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  decant_box_params p;
  decant_simulator* sim = NULL;
  CHECK(decant_box_params_default(NULL) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_box_params_default(&p) == DECANT_OK);
  CHECK(decant_simulator_create_box(NULL, &p, &sim) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_solid_count(NULL, &n) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_set_solid_pose(NULL, 0, identity) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_step(NULL, 1) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_particle_count(NULL, &n) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_positions(NULL, f, 3) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_velocities(NULL, f, 3) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_ids(NULL, id, 1) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_stats(NULL, &st) == DECANT_ERROR_NULL_ARGUMENT);
  {
    decant_faults f;
    f.size = sizeof f;
    CHECK(decant_simulator_faults(NULL, &f, &f) == DECANT_ERROR_NULL_ARGUMENT);
    CHECK(decant_plan_iteration_faults(NULL, 0, &f) == DECANT_ERROR_NULL_ARGUMENT);
  }
  decant_simulator_destroy(NULL); /* accepted */
}

static void test_box(decant_context* ctx) {
  decant_simulator* sim = NULL;
  decant_box_params p;
  size_t n = 0, solids = 99, i;
  float *xyz, *vel;
  uint32_t* ids;
  decant_step_stats st;
  double zmax = -1e9, zmin = 1e9;
  log_counts logs;
  const double identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  memset(&logs, 0, sizeof logs);
  CHECK(decant_context_set_log(ctx, on_log, DECANT_LOG_DEBUG, &logs) == DECANT_OK);

  /* A small dam: 0.3 m box, liquid block 0.15 x 0.3 x 0.15 m at voxel 0.025 m. */
  CHECK(decant_box_params_default(&p) == DECANT_OK);
  p.voxel_size = 0.025;
  p.domain_hi[0] = p.domain_hi[1] = p.domain_hi[2] = 0.3;
  p.liquid_hi[0] = 0.15;
  p.liquid_hi[1] = 0.3;
  p.liquid_hi[2] = 0.15;
  CHECK(decant_simulator_create_box(ctx, NULL, &sim) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_create_box(ctx, &p, NULL) == DECANT_ERROR_NULL_ARGUMENT);
  p.liquid_hi[0] = -1; /* liquid box inverted */
  CHECK(decant_simulator_create_box(ctx, &p, &sim) == DECANT_ERROR_INVALID_ARGUMENT);
  CHECK(sim == NULL);
  CHECK(logs.level[DECANT_LOG_ERROR] >= 1); /* errors reach the log callback */
  p.liquid_hi[0] = 0.15;
  p.domain_lo[1] = NAN; /* not finite */
  CHECK(decant_simulator_create_box(ctx, &p, &sim) == DECANT_ERROR_INVALID_ARGUMENT);
  p.domain_lo[1] = 0;
  p.voxel_size = -1; /* the model refuses it */
  CHECK(decant_simulator_create_box(ctx, &p, &sim) != DECANT_OK);
  CHECK(strlen(decant_last_error(ctx)) > 0);
  /* Memory budget (issue 10): a 1 mm voxel over the default 1 m box would seed ~8e9
   * particles (~2.4 TB): refused before seeding with the default budget (half of this
   * machine's memory), the estimate in the message; the small dam is refused under a 100 kB
   * budget (3,456 particles need ~1 MB) and accepted again with the default. */
  {
    decant_box_params big;
    CHECK(decant_box_params_default(&big) == DECANT_OK);
    big.voxel_size = 0.001;
    big.liquid_hi[0] = big.liquid_hi[1] = big.liquid_hi[2] = 1.0;
    CHECK(decant_simulator_create_box(ctx, &big, &sim) == DECANT_ERROR_INVALID_ARGUMENT);
    CHECK(sim == NULL);
    CHECK(strstr(decant_last_error(ctx), "memory budget") != NULL);
    CHECK(strstr(decant_last_error(ctx), "voxel_size") != NULL);
    CHECK(strstr(decant_last_error(ctx), "particles") != NULL);
    CHECK(strstr(decant_last_error(ctx), "TB") != NULL);
    p.voxel_size = 0.025;
    CHECK(decant_context_set_memory_budget(ctx, 1e5) == DECANT_OK);
    CHECK(decant_simulator_create_box(ctx, &p, &sim) == DECANT_ERROR_INVALID_ARGUMENT);
    CHECK(sim == NULL);
    CHECK(strstr(decant_last_error(ctx), "decant_context_set_memory_budget 100 kB") != NULL);
    CHECK(decant_context_set_memory_budget(ctx, 0) == DECANT_OK);
  }
  p.voxel_size = 0.025;
  CHECK(decant_simulator_create_box(ctx, &p, &sim) == DECANT_OK);
  CHECK(sim != NULL);
  if (!sim) return;

  CHECK(decant_simulator_particle_count(sim, &n) == DECANT_OK);
  CHECK(n == 6 * 12 * 6 * 8); /* 8 per voxel over 6 x 12 x 6 voxels */
  CHECK(decant_simulator_particle_count(sim, NULL) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_solid_count(sim, NULL) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_solid_count(sim, &solids) == DECANT_OK && solids == 0);
  CHECK(decant_simulator_set_solid_pose(sim, 0, identity) == DECANT_ERROR_INVALID_ARGUMENT);
  CHECK(strstr(decant_last_error(ctx), "solid 0 of 0") != NULL);
  CHECK(decant_simulator_set_solid_pose(sim, 0, NULL) == DECANT_ERROR_NULL_ARGUMENT);
  /* Wrong order: statistics before any step. */
  CHECK(decant_simulator_stats(sim, &st) == DECANT_ERROR_INVALID_STATE);
  CHECK(decant_simulator_stats(sim, NULL) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_step(sim, -1) == DECANT_ERROR_INVALID_ARGUMENT);
  CHECK(decant_simulator_step(sim, 0) == DECANT_OK);
  CHECK(decant_simulator_stats(sim, &st) == DECANT_ERROR_INVALID_STATE); /* zero steps are no step */
  {
    decant_faults f;
    f.size = sizeof f;
    CHECK(decant_simulator_faults(sim, &f, NULL) == DECANT_ERROR_INVALID_STATE);
  }

  logs.level[DECANT_LOG_DEBUG] = 0;
  CHECK(decant_simulator_step(sim, 20) == DECANT_OK);
  CHECK(logs.level[DECANT_LOG_DEBUG] == 20); /* one statistics line per step */
  CHECK(decant_simulator_stats(sim, &st) == DECANT_OK);
  CHECK(st.step == 20);
  CHECK(fabs(st.time - 0.2) < 1e-9);
  CHECK(st.pressure_iterations > 0 && st.active_voxels > 0 && st.substeps >= 1);
  /* Fault counts (decant.h, size-versioned decant_faults): the dam stays finite, converged
   * and inside its walls; the CFL split (model cfl 2 voxels per substep) keeps every
   * particle within it, 2.5 allowing the RK2 overshoot engine/faults.h describes. The
   * struct's size is checked before anything is written. */
  {
    decant_faults last, total, small;
    memset(&last, 0x5a, sizeof last);
    memset(&total, 0x5a, sizeof total);
    last.size = total.size = sizeof(decant_faults);
    small.size = sizeof(decant_faults) - 1;
    small.steps = 12345;
    CHECK(decant_simulator_faults(sim, NULL, NULL) == DECANT_ERROR_NULL_ARGUMENT);
    CHECK(decant_simulator_faults(sim, &small, NULL) == DECANT_ERROR_INVALID_ARGUMENT);
    CHECK(strstr(decant_last_error(ctx), "decant_faults.size") != NULL);
    CHECK(small.steps == 12345); /* untouched */
    CHECK(decant_simulator_faults(sim, &last, &small) == DECANT_ERROR_INVALID_ARGUMENT);
    CHECK(last.steps == 0x5a5a5a5a); /* nothing written when either is refused */
    CHECK(decant_simulator_faults(sim, &last, &total) == DECANT_OK);
    CHECK(last.size == sizeof(decant_faults) && total.size == sizeof(decant_faults));
    CHECK(last.steps == 1 && total.steps == 20);
    CHECK(total.non_finite == 0 && total.pressure_unconverged == 0 && total.pressure_unconverged_steps == 0);
    CHECK(total.escaped_particles == 0 && total.first_escape_step == -1);
    CHECK(total.max_cfl > 0 && total.max_cfl < 2.5 && last.max_cfl <= total.max_cfl);
    CHECK(last.cfl_overruns <= total.cfl_overruns);
    memset(&total, 0, sizeof total);
    total.size = sizeof total;
    CHECK(decant_simulator_faults(sim, NULL, &total) == DECANT_OK && total.steps == 20);
    CHECK(decant_simulator_step(sim, 1) == DECANT_OK);
    CHECK(decant_simulator_faults(sim, &last, &total) == DECANT_OK && last.steps == 1 && total.steps == 21);
  }

  xyz = (float*)malloc(3 * n * sizeof(float));
  vel = (float*)malloc(3 * n * sizeof(float));
  ids = (uint32_t*)malloc(n * sizeof(uint32_t));
  CHECK(decant_simulator_positions(sim, xyz, 3 * n - 1) == DECANT_ERROR_BUFFER_TOO_SMALL);
  CHECK(strstr(decant_last_error(ctx), "needed") != NULL);
  CHECK(decant_simulator_positions(sim, xyz, 0) == DECANT_ERROR_BUFFER_TOO_SMALL);
  CHECK(decant_simulator_positions(sim, NULL, 3 * n) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_velocities(sim, vel, 3 * n - 1) == DECANT_ERROR_BUFFER_TOO_SMALL);
  CHECK(decant_simulator_velocities(sim, NULL, 3 * n) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_ids(sim, ids, n - 1) == DECANT_ERROR_BUFFER_TOO_SMALL);
  CHECK(decant_simulator_ids(sim, NULL, n) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_positions(sim, xyz, 3 * n) == DECANT_OK);
  CHECK(decant_simulator_velocities(sim, vel, 3 * n) == DECANT_OK);
  CHECK(decant_simulator_ids(sim, ids, n) == DECANT_OK);
  for (i = 0; i < n; ++i) {
    if (xyz[3 * i + 2] > zmax) zmax = xyz[3 * i + 2];
    if (xyz[3 * i + 2] < zmin) zmin = xyz[3 * i + 2];
  }
  /* The dam collapses: everything stays in the box, nothing rises above the start height
   * (0.15 m; 0.16 allows a splash of 0.4 voxel). */
  CHECK(zmin >= 0.0 && zmax <= 0.3);
  CHECK(zmax < 0.16);
  {
    /* ids are a permutation of 0..n-1 */
    char* seen = (char*)calloc(n, 1);
    int ok = 1;
    for (i = 0; i < n; ++i) {
      if (ids[i] >= n || seen[ids[i]]) ok = 0;
      else seen[ids[i]] = 1;
    }
    CHECK(ok);
    free(seen);
  }
  free(xyz);
  free(vel);
  free(ids);
  decant_simulator_destroy(sim);
  CHECK(decant_context_set_log(ctx, NULL, DECANT_LOG_INFO, NULL) == DECANT_OK);
}

/* ---- against the CLI ------------------------------------------------------------------- */

/* A frame as frame_dump prints it: "step time n", then "id x y z vx vy vz" by id. */
typedef struct dump {
  int step;
  double time;
  size_t n;
  float* pv; /* 6 per particle, by id */
} dump;

static int read_dump(const char* path, dump* d) {
  FILE* f = fopen(path, "r");
  char line[512];
  size_t i;
  memset(d, 0, sizeof *d);
  if (!f) {
    fprintf(stderr, "cannot open %s\n", path);
    return 0;
  }
  if (!fgets(line, sizeof line, f) || sscanf(line, "%d %lf %zu", &d->step, &d->time, &d->n) != 3) {
    fclose(f);
    return 0;
  }
  d->pv = (float*)calloc(6 * d->n + 1, sizeof(float));
  for (i = 0; i < d->n; ++i) {
    char* p = line;
    long id;
    int k;
    if (!fgets(line, sizeof line, f)) break;
    id = strtol(p, &p, 10);
    if (id < 0 || (size_t)id >= d->n) break;
    for (k = 0; k < 6; ++k) d->pv[6 * id + k] = strtof(p, &p); /* 9 digits: exact float */
  }
  fclose(f);
  return i == d->n;
}

/* Largest |api - cli| over the particles (positions: k0 = 0, velocities: k0 = 3). */
static double max_diff(const dump* d, const float* xyz, const uint32_t* ids, size_t n, int k0) {
  double m = 0;
  size_t j;
  int a;
  for (j = 0; j < n; ++j)
    for (a = 0; a < 3; ++a) {
      const double e = fabs((double)xyz[3 * j + a] - (double)d->pv[6 * ids[j] + k0 + a]);
      if (e > m) m = e;
    }
  return m;
}

static char* read_text(const char* path) {
  FILE* f = fopen(path, "rb");
  long len;
  char* s;
  if (!f) return NULL;
  fseek(f, 0, SEEK_END);
  len = ftell(f);
  fseek(f, 0, SEEK_SET);
  s = (char*)calloc((size_t)len + 1, 1);
  if (fread(s, 1, (size_t)len, f) != (size_t)len) {
    free(s);
    s = NULL;
  }
  fclose(f);
  return s;
}

/* The number after "key": in `json`, searched from `from` on (NAN if absent). */
static double json_number(const char* json, const char* from, const char* key) {
  char pat[64];
  const char* p = from ? strstr(json, from) : json;
  if (!p) return NAN;
  snprintf(pat, sizeof pat, "\"%s\":", key);
  p = strstr(p, pat);
  return p ? strtod(p + strlen(pat), NULL) : NAN;
}

/* Every field of `f` against the "faults" object of `json` (from `from` on): exactly equal
 * (integers; max_cfl is printed shortest-round-trip). Returns the number of differences. */
static int faults_differ(const decant_faults* f, const char* json, const char* from, const char* label) {
  const double got[8] = {(double)f->steps,        (double)f->non_finite,
                         (double)f->pressure_unconverged, (double)f->pressure_unconverged_steps,
                         (double)f->cfl_overruns, f->max_cfl,
                         (double)f->escaped_particles, (double)f->first_escape_step};
  static const char* const keys[8] = {"steps", "non_finite", "pressure_unconverged", "pressure_unconverged_steps",
                                      "cfl_overruns", "max_cfl", "escaped_particles", "first_escape_step"};
  int k, bad = 0;
  for (k = 0; k < 8; ++k) {
    const double want = json_number(json, from, keys[k]);
    if (got[k] != want) {
      fprintf(stderr, "%s: faults.%s is %.17g in the API, %.17g in the file\n", label, keys[k], got[k], want);
      ++bad;
    }
  }
  return bad;
}

static void test_against_cli(const char* scene_path, const char* ref) {
  decant_context* ctx = NULL;
  decant_scene* scene = NULL;
  decant_simulator* sim = NULL;
  log_counts logs;
  char path[1024];
  size_t n = 0, solids = 0;
  float *xyz, *vel;
  uint32_t* ids;
  dump d0, d20;
  decant_step_stats st;
  memset(&logs, 0, sizeof logs);
  CHECK(decant_context_create(&ctx) == DECANT_OK);
  /* One thread, as the CLI reference ran (results are bitwise thread-count independent). */
  CHECK(decant_context_set_threads(ctx, 1) == DECANT_OK);
  CHECK(decant_context_set_log(ctx, on_log, DECANT_LOG_INFO, &logs) == DECANT_OK);
  CHECK(decant_scene_load_file(ctx, scene_path, &scene) == DECANT_OK);
  if (!scene) {
    fprintf(stderr, "%s\n", decant_last_error(ctx));
    return;
  }
  CHECK(strstr(logs.last_info, "small_pour") != NULL); /* the load was logged */

  /* --- simulation: the source held still at q_1, 20 steps, against `decant simulate` --- */
  CHECK(decant_simulator_create(ctx, scene, &sim) == DECANT_OK);
  {
    /* Poses that are not rigid transforms are refused and change nothing. */
    const double sheared[16] = {1, 0.5, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    const double mirrored[16] = {-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    double nan_pose[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    nan_pose[3] = NAN;
    CHECK(decant_simulator_set_solid_pose(sim, 0, sheared) == DECANT_ERROR_INVALID_ARGUMENT);
    CHECK(strstr(decant_last_error(ctx), "rigid") != NULL);
    CHECK(decant_simulator_set_solid_pose(sim, 0, mirrored) == DECANT_ERROR_INVALID_ARGUMENT);
    CHECK(decant_simulator_set_solid_pose(sim, 1, nan_pose) == DECANT_ERROR_INVALID_ARGUMENT);
    CHECK(decant_simulator_set_solid_pose(sim, 3, sheared) == DECANT_ERROR_INVALID_ARGUMENT); /* 3 solids */
  }
  CHECK(decant_simulator_particle_count(sim, &n) == DECANT_OK);
  CHECK(decant_simulator_solid_count(sim, &solids) == DECANT_OK && solids == 3); /* glass, tank, table */
  snprintf(path, sizeof path, "%s/still/frame_000000.txt", ref);
  CHECK(read_dump(path, &d0));
  snprintf(path, sizeof path, "%s/still/frame_000020.txt", ref);
  CHECK(read_dump(path, &d20));
  CHECK(n > 300 && n == d0.n && n == d20.n);
  if (n == d0.n && n == d20.n && n > 0) {
    xyz = (float*)malloc(3 * n * sizeof(float));
    vel = (float*)malloc(3 * n * sizeof(float));
    ids = (uint32_t*)malloc(n * sizeof(uint32_t));
    CHECK(decant_simulator_positions(sim, xyz, 3 * n) == DECANT_OK);
    CHECK(decant_simulator_ids(sim, ids, n) == DECANT_OK);
    /* Step 0: the same seeding placed by the same pose: bitwise. */
    CHECK(max_diff(&d0, xyz, ids, n, 0) == 0.0);
    CHECK(decant_simulator_step(sim, 20) == DECANT_OK);
    CHECK(decant_simulator_stats(sim, &st) == DECANT_OK && st.step == 20 && fabs(st.time - d20.time) < 1e-12);
    /* The faults of the 20 steps: those of `decant simulate --steps 20` (the same run). */
    {
      decant_faults total;
      char* still;
      total.size = sizeof total;
      snprintf(path, sizeof path, "%s/still/simulate.json", ref);
      still = read_text(path);
      CHECK(still != NULL);
      CHECK(decant_simulator_faults(sim, NULL, &total) == DECANT_OK && total.steps == 20);
      if (still) CHECK(faults_differ(&total, still, "\"faults\": {", "simulator, still/simulate.json") == 0);
      CHECK(total.max_cfl > 0); /* a real figure was compared, not two zeros */
      free(still);
    }
    CHECK(decant_simulator_positions(sim, xyz, 3 * n) == DECANT_OK);
    CHECK(decant_simulator_velocities(sim, vel, 3 * n) == DECANT_OK);
    CHECK(decant_simulator_ids(sim, ids, n) == DECANT_OK);
    /* Step 20: the same engine on the same model and state at one thread: bitwise equal
     * (the engine is deterministic; a held pose is the same pose every step). */
    {
      const double dp = max_diff(&d20, xyz, ids, n, 0), dv = max_diff(&d20, vel, ids, n, 3);
      if (dp != 0.0 || dv != 0.0) fprintf(stderr, "step 20: |dx| <= %g m, |dv| <= %g m/s\n", dp, dv);
      CHECK(dp == 0.0);
      CHECK(dv == 0.0);
    }
    free(xyz);
    free(vel);
    free(ids);
  }
  free(d0.pv);
  free(d20.pv);
  decant_simulator_destroy(sim);

  /* --- plan: init + the simulation of Q_C2, against `decant plan --max-iterations 0` --- */
  {
    decant_plan_options o;
    decant_plan* plan = NULL;
    decant_outcome out;
    decant_iteration it;
    size_t rows = 0, dofs = 0, count = 0, r, c;
    double dt = 0, worst = 0;
    double* q;
    const char* name = NULL;
    const char* json = NULL;
    char* csv;
    char* record;
    decant_plan_options_default(&o);
    o.max_iterations = 0;
    CHECK(decant_plan_run(ctx, scene, &o, &plan) == DECANT_OK);
    if (!plan) {
      fprintf(stderr, "%s\n", decant_last_error(ctx));
      goto done;
    }
    CHECK(decant_plan_trajectory_size(plan, &rows, &dofs, &dt) == DECANT_OK);
    CHECK(decant_plan_trajectory_size(plan, NULL, &dofs, &dt) == DECANT_ERROR_NULL_ARGUMENT);
    CHECK(decant_plan_trajectory_size(plan, &rows, NULL, &dt) == DECANT_ERROR_NULL_ARGUMENT);
    CHECK(decant_plan_trajectory_size(plan, &rows, &dofs, NULL) == DECANT_ERROR_NULL_ARGUMENT);
    CHECK(dofs == 7 && rows > 2 && fabs(dt - 0.01) < 1e-15);
    q = (double*)malloc(rows * dofs * sizeof(double));
    CHECK(decant_plan_trajectory(plan, q, rows * dofs - 1) == DECANT_ERROR_BUFFER_TOO_SMALL);
    CHECK(decant_plan_trajectory(plan, NULL, rows * dofs) == DECANT_ERROR_NULL_ARGUMENT);
    CHECK(decant_plan_trajectory(plan, q, rows * dofs) == DECANT_OK);
    CHECK(decant_plan_joint_name(plan, 0, &name) == DECANT_OK && strcmp(name, "iiwa_joint_1") == 0);
    CHECK(decant_plan_joint_name(plan, dofs, &name) == DECANT_ERROR_INVALID_ARGUMENT);
    CHECK(decant_plan_joint_name(plan, 0, NULL) == DECANT_ERROR_NULL_ARGUMENT);

    /* trajectory.csv: 17 significant digits, so the CLI's values read back bitwise. */
    snprintf(path, sizeof path, "%s/plan/trajectory.csv", ref);
    csv = read_text(path);
    CHECK(csv != NULL);
    if (csv) {
      char* p = strchr(csv, '\n');
      size_t read_rows = 0;
      CHECK(strncmp(csv, "time,iiwa_joint_1,", 18) == 0);
      for (r = 0; p && r < rows; ++r) {
        const double t = strtod(p + 1, &p);
        CHECK(fabs(t - (double)r * dt) < 1e-9);
        for (c = 0; c < dofs; ++c) {
          const double v = strtod(p + 1, &p); /* skips the comma */
          const double e = fabs(v - q[r * dofs + c]);
          if (e > worst) worst = e;
        }
        ++read_rows;
        p = strchr(p, '\n');
        if (p && p[1] == '\0') p = NULL;
      }
      CHECK(read_rows == rows);
      if (worst != 0.0) fprintf(stderr, "plan: trajectory differs from the CLI's by %g rad\n", worst);
      CHECK(worst == 0.0); /* same optimizer, same inputs, one thread each */
      free(csv);
    }
    free(q);

    CHECK(decant_plan_iteration_count(plan, &count) == DECANT_OK && count == 2);
    CHECK(decant_plan_iteration_count(plan, NULL) == DECANT_ERROR_NULL_ARGUMENT);
    CHECK(decant_plan_iteration(plan, 1, &it) == DECANT_OK && it.k == 2 && it.simulated == 1 && it.feasible == 1);
    CHECK(decant_plan_iteration(plan, 2, &it) == DECANT_ERROR_INVALID_ARGUMENT);
    CHECK(decant_plan_iteration(plan, 0, NULL) == DECANT_ERROR_NULL_ARGUMENT);
    CHECK(decant_plan_outcome(plan, NULL) == DECANT_ERROR_NULL_ARGUMENT);
    CHECK(decant_plan_outcome(plan, &out) == DECANT_OK);
    CHECK(fabs(out.in_target + out.in_source + out.spilled - 1.0) < 1e-12);
    CHECK(out.particles == n);
    snprintf(path, sizeof path, "%s/plan/plan.json", ref);
    record = read_text(path);
    CHECK(record != NULL);
    if (record) {
      /* plan.json prints doubles shortest-round-trip: the fractions compare exactly. */
      CHECK(json_number(record, "\"final\"", "in_target") == out.in_target);
      CHECK(json_number(record, "\"final\"", "in_source") == out.in_source);
      CHECK(json_number(record, "\"final\"", "spilled") == out.spilled);
      CHECK(json_number(record, "\"final\"", "particles") == (double)out.particles);
      free(record);
    }
    /* `decant simulate --trajectory plan/trajectory.csv` is the same pass again: the same
     * outcome, exactly. */
    snprintf(path, sizeof path, "%s/pour/simulate.json", ref);
    record = read_text(path);
    CHECK(record != NULL);
    if (record) {
      CHECK(json_number(record, "\"outcome\"", "in_target") == out.in_target);
      CHECK(json_number(record, "\"outcome\"", "in_source") == out.in_source);
      CHECK(json_number(record, "\"outcome\"", "spilled") == out.spilled);
      free(record);
    }
    CHECK(decant_plan_record_json(plan, NULL) == DECANT_ERROR_NULL_ARGUMENT);
    CHECK(decant_plan_record_json(plan, &json) == DECANT_OK && strstr(json, "\"iterations\"") != NULL);
    /* Fault counts (issue 10) of the one simulated pass, three ways: the API's record, the
     * CLI's plan.json (iteration 1 has "faults": null, so the first "faults" object is
     * iteration 2's) and `decant simulate` of the planned trajectory: exactly equal. */
    {
      static const char* const keys[] = {"steps", "non_finite", "pressure_unconverged", "cfl_overruns",
                                         "max_cfl", "escaped_particles", "first_escape_step"};
      char* cli_plan;
      char* cli_pour;
      size_t k;
      snprintf(path, sizeof path, "%s/plan/plan.json", ref);
      cli_plan = read_text(path);
      snprintf(path, sizeof path, "%s/pour/simulate.json", ref);
      cli_pour = read_text(path);
      CHECK(cli_plan != NULL && cli_pour != NULL);
      if (cli_plan && cli_pour) {
        decant_faults f;
        f.size = sizeof f;
        CHECK(decant_plan_iteration_faults(plan, 0, &f) == DECANT_ERROR_INVALID_STATE); /* k = 1: not simulated */
        CHECK(decant_plan_iteration_faults(plan, 2, &f) == DECANT_ERROR_INVALID_ARGUMENT);
        CHECK(decant_plan_iteration_faults(plan, 1, NULL) == DECANT_ERROR_NULL_ARGUMENT);
        f.size = 0;
        CHECK(decant_plan_iteration_faults(plan, 1, &f) == DECANT_ERROR_INVALID_ARGUMENT);
        f.size = sizeof f;
        CHECK(decant_plan_iteration_faults(plan, 1, &f) == DECANT_OK && f.steps == (int)(rows - 1));
        CHECK(faults_differ(&f, cli_plan, "\"faults\": {", "plan iteration 2, plan.json") == 0);
        CHECK(faults_differ(&f, cli_pour, "\"faults\": {", "plan iteration 2, pour/simulate.json") == 0);
        CHECK(faults_differ(&f, json, "\"faults\": {", "plan iteration 2, decant_plan_record_json") == 0);
        CHECK(json_number(json, "\"faults\": {", "steps") == (double)(rows - 1));
        for (k = 0; k < sizeof keys / sizeof keys[0]; ++k) {
          const double a = json_number(json, "\"faults\": {", keys[k]);
          const double b = json_number(cli_plan, "\"faults\": {", keys[k]);
          const double c = json_number(cli_pour, "\"faults\": {", keys[k]);
          if (!(a == b && b == c)) fprintf(stderr, "faults.%s: API %g, plan.json %g, simulate.json %g\n", keys[k], a, b, c);
          CHECK(a == b && b == c);
        }
      }
      free(cli_plan);
      free(cli_pour);
    }
    decant_plan_destroy(plan);
  }
  /* --- cancellation from the progress callback: the pass stops within one step --- */
  {
    decant_plan_options o;
    decant_plan* plan = NULL;
    cancel_state c;
    size_t count = 0, rows = 0, dofs = 0;
    double dt = 0;
    memset(&c, 0, sizeof c);
    decant_plan_options_default(&o);
    o.max_iterations = 0;
    o.cancel = &c.flag;
    o.progress = cancel_on_progress;
    o.user = &c;
    CHECK(decant_plan_run(ctx, scene, &o, &plan) == DECANT_ERROR_CANCELLED);
    CHECK(c.set_at == 3);
    /* The flag is read as soon as the callback returns: no further step runs. */
    CHECK(c.steps_after == 0);
    CHECK(strstr(decant_last_error(ctx), "cancelled") != NULL);
    CHECK(plan != NULL);
    if (plan) {
      /* What was completed stays readable: iteration 1 (Q_C1), not yet simulated. */
      CHECK(decant_plan_iteration_count(plan, &count) == DECANT_OK && count == 1);
      CHECK(decant_plan_trajectory_size(plan, &rows, &dofs, &dt) == DECANT_OK && rows == 121 && dofs == 7);
      decant_plan_destroy(plan);
    }
  }
  /* --- cancellation during the initialization passes (issue 10): the optimizer polls the
   * flag before every objective evaluation, so a flag set as the passes begin stops pass 1
   * before its first evaluation (before the fix the two passes ran to their end and the
   * flag was seen at the simulation's first step) --- */
  {
    int init_only;
    for (init_only = 0; init_only <= 1; ++init_only) {
      decant_plan_options o;
      decant_plan* plan = NULL;
      cancel_state c;
      size_t count = 99;
      memset(&c, 0, sizeof c);
      decant_plan_options_default(&o);
      o.max_iterations = 0;
      o.init_only = init_only;
      o.cancel = &c.flag;
      o.progress = cancel_at_initialization;
      o.user = &c;
      CHECK(decant_plan_run(ctx, scene, &o, &plan) == DECANT_ERROR_CANCELLED);
      CHECK(c.flag == 1);
      if (!strstr(decant_last_error(ctx), "optimization of pass1 after 0 evaluations"))
        fprintf(stderr, "init cancel (init_only %d): %s\n", init_only, decant_last_error(ctx));
      CHECK(strstr(decant_last_error(ctx), "optimization of pass1 after 0 evaluations") != NULL);
      CHECK(plan != NULL);
      if (plan) {
        CHECK(decant_plan_iteration_count(plan, &count) == DECANT_OK && count == 0);
        decant_plan_destroy(plan);
      }
    }
  }
done:
  decant_scene_destroy(scene);
  decant_context_destroy(ctx);
}

int main(int argc, char** argv) {
  decant_context* ctx = NULL;
  if (argc == 3) {
    test_against_cli(argv[1], argv[2]);
  } else {
    test_version_and_context();
    test_plan_null_handles();
    test_simulator_null_handles();
    CHECK(decant_context_create(&ctx) == DECANT_OK);
    test_scene_misuse(ctx);
    test_box(ctx);
    decant_context_destroy(ctx);
  }
  printf("%d passed, %d failed\n", passed, failed);
  return failed == 0 ? 0 : 1;
}
