/* The C API from C99 (not C++): a small simulation, then every misuse the header names.
 * Exits non-zero on any failed check. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "decant.h"

static int failed = 0, passed = 0;
#define CHECK(cond)                                                    \
  do {                                                                 \
    if (cond) {                                                        \
      ++passed;                                                        \
    } else {                                                           \
      ++failed;                                                        \
      fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #cond); \
    }                                                                  \
  } while (0)

static int log_calls = 0;
static void on_log(decant_log_level level, const char* message, void* user) {
  (void)level;
  (void)message;
  ++*(int*)user;
}

int main(void) {
  decant_context* ctx = NULL;
  decant_simulator* sim = NULL;
  decant_box_params p;
  size_t n = 0, solids = 99;
  float* xyz;
  float* vel;
  uint32_t* ids;
  decant_step_stats st;
  double zmax = -1e9, zmin = 1e9;
  size_t i;
  const double identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  const double sheared[16] = {1, 0.5, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};

  CHECK(strlen(decant_version()) >= 5);
  CHECK(decant_api_version() == DECANT_API_VERSION);
  CHECK(strcmp(decant_status_string(DECANT_ERROR_BUFFER_TOO_SMALL), "buffer too small") == 0);
  CHECK(strcmp(decant_last_error(NULL), "") == 0);

  /* Misuse before a context exists: statuses, no crash. */
  CHECK(decant_context_create(NULL) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_box_params_default(NULL) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_create_box(NULL, &p, &sim) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_context_set_threads(NULL, 1) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_step(NULL, 1) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_particle_count(NULL, &n) == DECANT_ERROR_NULL_ARGUMENT);
  decant_context_destroy(NULL);   /* accepted */
  decant_simulator_destroy(NULL); /* accepted */

  CHECK(decant_context_create(&ctx) == DECANT_OK);
  CHECK(decant_context_set_log(ctx, on_log, DECANT_LOG_WARN, &log_calls) == DECANT_OK);
  CHECK(decant_context_set_log(ctx, on_log, (decant_log_level)17, &log_calls) == DECANT_ERROR_INVALID_ARGUMENT);
  CHECK(strstr(decant_last_error(ctx), "level") != NULL);
  CHECK(decant_context_set_threads(ctx, -3) == DECANT_ERROR_INVALID_ARGUMENT);
  CHECK(decant_context_set_threads(ctx, 2) == DECANT_OK);
  CHECK(strcmp(decant_last_error(ctx), "") == 0); /* success clears the message */

  /* A small dam: 0.3 m box, liquid block 0.15 x 0.3 x 0.15 m at voxel 0.025 m. */
  CHECK(decant_box_params_default(&p) == DECANT_OK);
  p.voxel_size = 0.025;
  p.domain_hi[0] = p.domain_hi[1] = p.domain_hi[2] = 0.3;
  p.liquid_hi[0] = 0.15;
  p.liquid_hi[1] = 0.3;
  p.liquid_hi[2] = 0.15;
  CHECK(decant_simulator_create_box(ctx, NULL, &sim) == DECANT_ERROR_NULL_ARGUMENT);
  p.liquid_hi[0] = -1; /* liquid box inverted */
  CHECK(decant_simulator_create_box(ctx, &p, &sim) == DECANT_ERROR_INVALID_ARGUMENT);
  CHECK(sim == NULL);
  CHECK(log_calls >= 1); /* errors reach the log callback */
  p.liquid_hi[0] = 0.15;
  p.voxel_size = -1; /* the model refuses it */
  CHECK(decant_simulator_create_box(ctx, &p, &sim) != DECANT_OK);
  CHECK(strlen(decant_last_error(ctx)) > 0);
  p.voxel_size = 0.025;
  CHECK(decant_simulator_create_box(ctx, &p, &sim) == DECANT_OK);
  CHECK(sim != NULL);

  CHECK(decant_simulator_particle_count(sim, &n) == DECANT_OK);
  CHECK(n == 6 * 12 * 6 * 8); /* 8 per voxel over 6 x 12 x 6 voxels */
  CHECK(decant_simulator_particle_count(sim, NULL) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_solid_count(sim, &solids) == DECANT_OK && solids == 0);
  CHECK(decant_simulator_set_solid_pose(sim, 0, identity) == DECANT_ERROR_INVALID_ARGUMENT);
  CHECK(decant_simulator_set_solid_pose(sim, 0, NULL) == DECANT_ERROR_NULL_ARGUMENT);
  (void)sheared;
  CHECK(decant_simulator_stats(sim, &st) == DECANT_ERROR_INVALID_STATE); /* before a step */
  CHECK(decant_simulator_step(sim, -1) == DECANT_ERROR_INVALID_ARGUMENT);

  CHECK(decant_simulator_step(sim, 20) == DECANT_OK);
  CHECK(decant_simulator_stats(sim, &st) == DECANT_OK);
  CHECK(st.step == 20);
  CHECK(fabs(st.time - 0.2) < 1e-9);
  CHECK(st.pressure_iterations > 0 && st.active_voxels > 0 && st.substeps >= 1);

  xyz = (float*)malloc(3 * n * sizeof(float));
  vel = (float*)malloc(3 * n * sizeof(float));
  ids = (uint32_t*)malloc(n * sizeof(uint32_t));
  CHECK(decant_simulator_positions(sim, xyz, 3 * n - 1) == DECANT_ERROR_BUFFER_TOO_SMALL);
  CHECK(strstr(decant_last_error(ctx), "needed") != NULL);
  CHECK(decant_simulator_positions(sim, NULL, 3 * n) == DECANT_ERROR_NULL_ARGUMENT);
  CHECK(decant_simulator_ids(sim, ids, n - 1) == DECANT_ERROR_BUFFER_TOO_SMALL);
  CHECK(decant_simulator_positions(sim, xyz, 3 * n) == DECANT_OK);
  CHECK(decant_simulator_velocities(sim, vel, 3 * n) == DECANT_OK);
  CHECK(decant_simulator_ids(sim, ids, n) == DECANT_OK);
  for (i = 0; i < n; ++i) {
    if (xyz[3 * i + 2] > zmax) zmax = xyz[3 * i + 2];
    if (xyz[3 * i + 2] < zmin) zmin = xyz[3 * i + 2];
  }
  /* The dam collapses: everything stays in the box, nothing rises above the start height. */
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
  decant_context_destroy(ctx);
  printf("%d passed, %d failed\n", passed, failed);
  return failed == 0 ? 0 : 1;
}
