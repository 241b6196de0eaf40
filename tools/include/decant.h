/* decant.h — the C API of decant: plan how a robot arm pours liquid, with a FLIP liquid
 * simulation in the loop; or run the liquid simulation alone.
 *
 * Plain C99. Conventions:
 *  - Every function returns a decant_status (DECANT_OK = 0) except the version queries and
 *    the destroy functions. Nothing is thrown or longjmp'd across this boundary.
 *  - Objects are opaque handles made by *_create / *_load and freed by *_destroy
 *    (destroy accepts NULL). Handles are not thread-safe: use one from one thread at a time.
 *    Different handles may be used from different threads.
 *  - Errors: every call that fails stores a message in its context, read with
 *    decant_last_error(ctx); a call that succeeds clears it. The string stays valid until
 *    the next call on that context. A handle (scene, simulator, plan) belongs to the
 *    context it was made with, which must outlive it. With a NULL context a call returns
 *    DECANT_ERROR_NULL_ARGUMENT and nothing else.
 *  - No process-wide mutable state: the library sets no global (thread count, logger, signal
 *    handler); logging goes to the context's callback (none: silent), see "Logging" below.
 *  - Pointer arguments are non-null unless marked "nullable": a NULL one returns
 *    DECANT_ERROR_NULL_ARGUMENT (and changes nothing); "nullable" ones are optional. An
 *    out-pointer (`out`, `count`, ...) is written only on success, except that *out of a
 *    create/load/run call is set to NULL first.
 *  - Units SI, z up, angles in radians; poses as 4x4 row-major homogeneous matrices
 *    (world <- object).
 */
#ifndef DECANT_H
#define DECANT_H

#include <stddef.h>
#include <stdint.h>

#if defined(_WIN32)
#define DECANT_API __declspec(dllexport)
#else
#define DECANT_API __attribute__((visibility("default")))
#endif

#ifdef __cplusplus
extern "C" {
#endif

/* 1: the first release. 2: decant_faults, decant_simulator_faults, decant_plan_iteration_faults
 * (additions only: a client built against 1 works unchanged with a library of 2). */
#define DECANT_API_VERSION 2

typedef enum decant_status {
  DECANT_OK = 0,
  DECANT_ERROR_NULL_ARGUMENT = 1,   /* a non-null pointer argument was NULL */
  DECANT_ERROR_INVALID_ARGUMENT = 2,/* a value out of range (index, size, NaN...) */
  DECANT_ERROR_BUFFER_TOO_SMALL = 3,/* a caller buffer is smaller than the size query says */
  DECANT_ERROR_INVALID_STATE = 4,   /* calls in the wrong order (e.g. read a plan not run) */
  DECANT_ERROR_INPUT = 5,           /* a scene, URDF or mesh is wrong: see the message */
  DECANT_ERROR_NUMERICAL = 6,       /* NaN/Inf or a solver failure stopped the run */
  DECANT_ERROR_CANCELLED = 7,       /* the cancel flag was set */
  DECANT_ERROR_INFEASIBLE = 8,      /* the planner found no feasible trajectory */
  DECANT_ERROR_INTERNAL = 9         /* a bug: please report the message */
} decant_status;

typedef enum decant_log_level {
  DECANT_LOG_TRACE = 0, DECANT_LOG_DEBUG = 1, DECANT_LOG_INFO = 2,
  DECANT_LOG_WARN = 3, DECANT_LOG_ERROR = 4
} decant_log_level;

typedef struct decant_context decant_context;
typedef struct decant_scene decant_scene;
typedef struct decant_simulator decant_simulator;
typedef struct decant_plan decant_plan;

/* ---- version --------------------------------------------------------------------------- */
DECANT_API const char* decant_version(void);        /* "MAJOR.MINOR.PATCH", static */
DECANT_API int decant_api_version(void);             /* DECANT_API_VERSION of the library */
DECANT_API const char* decant_status_string(decant_status s); /* static, never NULL */

/* ---- context: errors, logging, threads --------------------------------------------------- */
/* out: non-null. */
DECANT_API decant_status decant_context_create(decant_context** out);
DECANT_API void decant_context_destroy(decant_context* ctx);
/* The message of the last call on ctx if it failed, else "". ctx: nullable (returns ""). */
DECANT_API const char* decant_last_error(const decant_context* ctx);
/* Logging. callback: nullable (NULL: no logging). Called from the thread that made the call,
 * never concurrently for one context, with messages at or above min_level:
 *   ERROR  the message of every failed call (the same text as decant_last_error);
 *   WARN   the planner's pass-1 reach warning (init_only runs);
 *   INFO   a scene loaded (file, robot, containers); a plan's set-up and each completed
 *          iteration (dQ, outcome fractions, seconds);
 *   DEBUG  every simulator step's statistics (substeps, pressure iterations and residual,
 *          active voxels, max speed, seconds); each phase of a plan as it starts.
 * Limitation: the C++ layers underneath report a few diagnostics of their own (a URDF visual
 * mesh not found, a mesh with defects, the pass-1 reach warning of a full plan, solver
 * residuals at debug level) through spdlog's default logger, which is process-wide: routing
 * them per context would need that logger changed for the whole process, so this library
 * leaves it alone (a host that uses spdlog itself decides where they go; by default spdlog
 * prints warnings to stdout). */
typedef void (*decant_log_fn)(decant_log_level level, const char* message, void* user);
DECANT_API decant_status decant_context_set_log(decant_context* ctx, decant_log_fn callback,
                                                decant_log_level min_level, void* user);
/* Worker threads for this context's calls (0: all cores). */
DECANT_API decant_status decant_context_set_threads(decant_context* ctx, int threads);
/* Memory budget of this context's simulators and plans, bytes (0: the default, half of the
 * physical memory or of the cgroup's memory.max). decant_simulator_create, _create_box and
 * decant_plan_run estimate the run's memory before seeding any particle (README,
 * "Reliability") and refuse one above the budget with the estimate in the message:
 * DECANT_ERROR_INVALID_ARGUMENT for box parameters, DECANT_ERROR_INPUT for a scene.
 * bytes: finite and >= 0. */
DECANT_API decant_status decant_context_set_memory_budget(decant_context* ctx, double bytes);

/* ---- scenes (the JSON format of the README) ---------------------------------------------- */
/* path, out: non-null. */
DECANT_API decant_status decant_scene_load_file(decant_context* ctx, const char* path,
                                                decant_scene** out);
/* json, out: non-null; base_dir: nullable (relative paths resolve from it; NULL: cwd). */
DECANT_API decant_status decant_scene_load_json(decant_context* ctx, const char* json,
                                                const char* base_dir, decant_scene** out);
DECANT_API void decant_scene_destroy(decant_scene* scene);

/* ---- the liquid simulator ----------------------------------------------------------------- */
typedef struct decant_box_params {
  double voxel_size;        /* m */
  double step_dt;           /* s per decant_simulator_step */
  double viscosity;         /* Pa s */
  double density;           /* kg/m^3 */
  double flip_ratio;        /* 0..1 */
  double domain_lo[3], domain_hi[3];  /* walls of the box */
  double liquid_lo[3], liquid_hi[3];  /* a block of liquid inside it */
} decant_box_params;
/* Fills p with the defaults (water in a 1 m box, voxel 0.04 m, dt 0.01 s). p: non-null. */
DECANT_API decant_status decant_box_params_default(decant_box_params* p);

/* A simulator of the scene's liquid and solids (robot held at its start pose). */
DECANT_API decant_status decant_simulator_create(decant_context* ctx, const decant_scene* scene,
                                                 decant_simulator** out);
/* A simulator from raw parameters: a walled box with one block of liquid. */
DECANT_API decant_status decant_simulator_create_box(decant_context* ctx,
                                                     const decant_box_params* params,
                                                     decant_simulator** out);
DECANT_API void decant_simulator_destroy(decant_simulator* sim);
DECANT_API decant_status decant_simulator_solid_count(decant_simulator* sim, size_t* count);
/* The pose solid `index` reaches at the end of the next step. pose: non-null, 16 doubles. */
DECANT_API decant_status decant_simulator_set_solid_pose(decant_simulator* sim, size_t index,
                                                         const double pose[16]);
DECANT_API decant_status decant_simulator_step(decant_simulator* sim, int steps);
DECANT_API decant_status decant_simulator_particle_count(decant_simulator* sim, size_t* count);
/* xyz: capacity floats (>= 3 * count) of positions / velocities; ids: capacity entries. */
DECANT_API decant_status decant_simulator_positions(decant_simulator* sim, float* xyz,
                                                    size_t capacity);
DECANT_API decant_status decant_simulator_velocities(decant_simulator* sim, float* xyz,
                                                     size_t capacity);
DECANT_API decant_status decant_simulator_ids(decant_simulator* sim, uint32_t* ids,
                                              size_t capacity);
typedef struct decant_step_stats {
  int step;                   /* steps completed */
  double time;                /* s */
  int substeps;
  size_t active_voxels;
  int pressure_iterations;
  double pressure_residual;   /* relative */
  double max_speed;           /* m/s */
  double seconds;             /* wall time of the last step */
} decant_step_stats;
DECANT_API decant_status decant_simulator_stats(decant_simulator* sim, decant_step_stats* out);
/* Numerical faults (README "Reliability"; engine/faults.h says which ones stop a step with
 * DECANT_ERROR_NUMERICAL): the same counts as the "faults" object of plan.json and
 * simulate.json. decant_step_stats keeps its layout (clients built against API version 1
 * keep working); the fault counts come in this struct instead, which is size-versioned:
 * set `size` to sizeof(decant_faults) before the call. The library writes only the fields
 * that lie within `size` bytes and sets `size` to the bytes it wrote, so a client built
 * against a later, longer struct learns which fields this library filled. A `size`
 * smaller than API version 2's struct is DECANT_ERROR_INVALID_ARGUMENT. */
typedef struct decant_faults {
  size_t size;                     /* in: sizeof(decant_faults); out: bytes written */
  int steps;                       /* steps counted */
  size_t non_finite;               /* NaN/Inf values a kernel wrote (non-zero only in a failed step) */
  long pressure_unconverged;       /* substeps whose pressure solve ended above tolerance */
  int pressure_unconverged_steps;  /* steps with at least one such substep */
  size_t cfl_overruns;             /* particle-substeps that moved beyond the CFL number of voxels */
  double max_cfl;                  /* the largest displacement of any substep, voxels */
  size_t escaped_particles;        /* particles outside the domain box, the most after any step */
  int first_escape_step;           /* the first step with a particle outside (-1: none) */
} decant_faults;
/* last_step: the faults of the last step run (steps = 1), a failed one included (its
 * counts stay readable after DECANT_ERROR_NUMERICAL); total: of every step since the
 * simulator was made, summed as plan.json sums a pass. Both nullable, not both NULL.
 * DECANT_ERROR_INVALID_STATE before any step. */
DECANT_API decant_status decant_simulator_faults(decant_simulator* sim, decant_faults* last_step,
                                                 decant_faults* total);

/* ---- the planner ---------------------------------------------------------------------------- */
/* progress: nullable; called from the calling thread with a label and done/total steps. */
typedef void (*decant_progress_fn)(const char* label, long done, long total, void* user);
typedef struct decant_plan_options {
  int init_only;                  /* 1: only the two initialization passes */
  int max_iterations;             /* refinement iterations (<= 0: the scene's) */
  const volatile int* cancel;     /* nullable: set *cancel != 0 (from any thread) to stop:
                                     a simulation pass stops within one step, the optimizer
                                     (the initialization passes, each refinement) within one
                                     objective evaluation; a flag set before
                                     decant_plan_run returns at once */
  decant_progress_fn progress;    /* nullable */
  void* user;                     /* passed to progress */
} decant_plan_options;
DECANT_API decant_status decant_plan_options_default(decant_plan_options* options);
/* Runs Algorithm 1 on the scene. ctx, scene, out: non-null; options: nullable (NULL: the
 * defaults). On DECANT_ERROR_INFEASIBLE or _CANCELLED *out is still set (what was completed
 * can be read: the completed iterations, the last one's trajectory); on other errors *out
 * is NULL. */
DECANT_API decant_status decant_plan_run(decant_context* ctx, const decant_scene* scene,
                                         const decant_plan_options* options, decant_plan** out);
DECANT_API void decant_plan_destroy(decant_plan* plan);
/* The final trajectory: rows x dofs doubles, row-major (q of row i at i * dofs). */
DECANT_API decant_status decant_plan_trajectory_size(decant_plan* plan, size_t* rows,
                                                     size_t* dofs, double* dt);
DECANT_API decant_status decant_plan_trajectory(decant_plan* plan, double* q, size_t capacity);
DECANT_API decant_status decant_plan_joint_name(decant_plan* plan, size_t dof, const char** name);
typedef struct decant_outcome {
  double in_target, in_source, spilled;  /* fractions of the particles, sum 1 */
  size_t particles;
} decant_outcome;
typedef struct decant_iteration {
  int k;                          /* 1, 2: initialization passes; >= 3: refinement */
  double delta_q;                 /* RMS joint change from the previous iteration (rad) */
  int simulated;                  /* 0 for iteration 1 */
  decant_outcome outcome;
  double seconds_simulate, seconds_analyse, seconds_optimize, seconds_wall;
  double busy_cores;
  double energy_total;
  int feasible;
} decant_iteration;
DECANT_API decant_status decant_plan_iteration_count(decant_plan* plan, size_t* count);
DECANT_API decant_status decant_plan_iteration(decant_plan* plan, size_t index,
                                               decant_iteration* out);
/* The faults of iteration `index`'s simulation pass (plan.json's "faults" of that iteration);
 * out->size as for decant_simulator_faults. DECANT_ERROR_INVALID_STATE for an iteration that
 * was not simulated (iteration 1; plan.json has "faults": null there). */
DECANT_API decant_status decant_plan_iteration_faults(decant_plan* plan, size_t index, decant_faults* out);
DECANT_API decant_status decant_plan_outcome(decant_plan* plan, decant_outcome* out);
/* The whole record as JSON (the schema of plan.json in the README); valid until the plan
 * is destroyed. json: non-null. */
DECANT_API decant_status decant_plan_record_json(decant_plan* plan, const char** json);

#ifdef __cplusplus
}
#endif

#endif /* DECANT_H */
