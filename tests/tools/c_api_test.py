#!/usr/bin/env python3
"""The C API through the standard library's ctypes (no third-party packages).

  c_api_test.py LIB                  a small dam break from raw parameters, results checked,
                                     misuse answered with statuses;
  c_api_test.py LIB SCENE REFDIR     the scene through the API and through the CLI (REFDIR:
                                     tests/tools/cli_reference.sh's output): a simulation of
                                     20 steps and the two initialization passes, compared.
"""
import ctypes as C
import json
import os
import struct
import sys

lib = C.CDLL(sys.argv[1])
OK, NULL_ARG, INVALID, SMALL, STATE, INPUT, NUMERICAL, CANCELLED = range(8)
LOG_DEBUG, LOG_INFO, LOG_WARN, LOG_ERROR = 1, 2, 3, 4


class BoxParams(C.Structure):
    _fields_ = [("voxel_size", C.c_double), ("step_dt", C.c_double), ("viscosity", C.c_double),
                ("density", C.c_double), ("flip_ratio", C.c_double),
                ("domain_lo", C.c_double * 3), ("domain_hi", C.c_double * 3),
                ("liquid_lo", C.c_double * 3), ("liquid_hi", C.c_double * 3)]


class StepStats(C.Structure):
    _fields_ = [("step", C.c_int), ("time", C.c_double), ("substeps", C.c_int),
                ("active_voxels", C.c_size_t), ("pressure_iterations", C.c_int),
                ("pressure_residual", C.c_double), ("max_speed", C.c_double), ("seconds", C.c_double)]


PROGRESS_FN = C.CFUNCTYPE(None, C.c_char_p, C.c_long, C.c_long, C.c_void_p)
LOG_FN = C.CFUNCTYPE(None, C.c_int, C.c_char_p, C.c_void_p)


class PlanOptions(C.Structure):
    _fields_ = [("init_only", C.c_int), ("max_iterations", C.c_int), ("cancel", C.POINTER(C.c_int)),
                ("progress", PROGRESS_FN), ("user", C.c_void_p)]


class Outcome(C.Structure):
    _fields_ = [("in_target", C.c_double), ("in_source", C.c_double), ("spilled", C.c_double),
                ("particles", C.c_size_t)]


class Iteration(C.Structure):
    _fields_ = [("k", C.c_int), ("delta_q", C.c_double), ("simulated", C.c_int), ("outcome", Outcome),
                ("seconds_simulate", C.c_double), ("seconds_analyse", C.c_double),
                ("seconds_optimize", C.c_double), ("seconds_wall", C.c_double),
                ("busy_cores", C.c_double), ("energy_total", C.c_double), ("feasible", C.c_int)]


P = C.c_void_p
SIGNATURES = {
    "decant_context_create": [C.POINTER(P)],
    "decant_context_set_log": [P, LOG_FN, C.c_int, P],
    "decant_context_set_threads": [P, C.c_int],
    "decant_context_set_memory_budget": [P, C.c_double],
    "decant_scene_load_file": [P, C.c_char_p, C.POINTER(P)],
    "decant_scene_load_json": [P, C.c_char_p, C.c_char_p, C.POINTER(P)],
    "decant_box_params_default": [C.POINTER(BoxParams)],
    "decant_simulator_create": [P, P, C.POINTER(P)],
    "decant_simulator_create_box": [P, C.POINTER(BoxParams), C.POINTER(P)],
    "decant_simulator_solid_count": [P, C.POINTER(C.c_size_t)],
    "decant_simulator_step": [P, C.c_int],
    "decant_simulator_particle_count": [P, C.POINTER(C.c_size_t)],
    "decant_simulator_positions": [P, C.POINTER(C.c_float), C.c_size_t],
    "decant_simulator_velocities": [P, C.POINTER(C.c_float), C.c_size_t],
    "decant_simulator_ids": [P, C.POINTER(C.c_uint32), C.c_size_t],
    "decant_simulator_stats": [P, C.POINTER(StepStats)],
    "decant_plan_options_default": [C.POINTER(PlanOptions)],
    "decant_plan_run": [P, P, C.POINTER(PlanOptions), C.POINTER(P)],
    "decant_plan_trajectory_size": [P, C.POINTER(C.c_size_t), C.POINTER(C.c_size_t), C.POINTER(C.c_double)],
    "decant_plan_trajectory": [P, C.POINTER(C.c_double), C.c_size_t],
    "decant_plan_joint_name": [P, C.c_size_t, C.POINTER(C.c_char_p)],
    "decant_plan_iteration_count": [P, C.POINTER(C.c_size_t)],
    "decant_plan_iteration": [P, C.c_size_t, C.POINTER(Iteration)],
    "decant_plan_outcome": [P, C.POINTER(Outcome)],
    "decant_plan_record_json": [P, C.POINTER(C.c_char_p)],
}
for name, args in SIGNATURES.items():
    f = getattr(lib, name)
    f.restype = C.c_int
    f.argtypes = args
for name in ["decant_context_destroy", "decant_scene_destroy", "decant_simulator_destroy", "decant_plan_destroy"]:
    getattr(lib, name).restype = None
    getattr(lib, name).argtypes = [P]
lib.decant_version.restype = C.c_char_p
lib.decant_last_error.restype = C.c_char_p
lib.decant_last_error.argtypes = [P]

passed = failed = 0


def check(cond, what):
    global passed, failed
    if cond:
        passed += 1
    else:
        failed += 1
        print("check failed:", what, file=sys.stderr)


def last_error(ctx):
    return lib.decant_last_error(ctx).decode()


def particles(sim, n):
    """Positions and velocities as {id: (x, y, z, vx, vy, vz)} (float32 values)."""
    pos, vel, ids = (C.c_float * (3 * n))(), (C.c_float * (3 * n))(), (C.c_uint32 * n)()
    check(lib.decant_simulator_positions(sim, pos, 3 * n) == OK, "positions")
    check(lib.decant_simulator_velocities(sim, vel, 3 * n) == OK, "velocities")
    check(lib.decant_simulator_ids(sim, ids, n) == OK, "ids")
    return {ids[j]: tuple(pos[3 * j:3 * j + 3]) + tuple(vel[3 * j:3 * j + 3]) for j in range(n)}


def as_float32(x):
    return struct.unpack("f", struct.pack("f", x))[0]


def read_dump(path):
    """frame_dump's text: 'step time n', then 'id x y z vx vy vz' (9 digits: exact float32)."""
    with open(path) as f:
        step, time, n = f.readline().split()
        rows = {}
        for line in f:
            v = line.split()
            rows[int(v[0])] = tuple(as_float32(float(x)) for x in v[1:])
    return int(step), float(time), int(n), rows


def box_test():
    check(len(lib.decant_version().decode()) >= 5, "version")
    ctx = P()
    check(lib.decant_context_create(C.byref(ctx)) == OK, "context")
    messages = []
    log = LOG_FN(lambda level, msg, user: messages.append((level, msg.decode())))
    check(lib.decant_context_set_log(ctx, log, LOG_DEBUG, None) == OK, "set log")
    p = BoxParams()
    lib.decant_box_params_default(C.byref(p))
    p.voxel_size = 0.025
    for a in range(3):
        p.domain_hi[a] = 0.3
    p.liquid_hi[0], p.liquid_hi[1], p.liquid_hi[2] = 0.15, 0.3, 0.15
    sim = P()
    check(lib.decant_simulator_create_box(ctx, C.byref(p), C.byref(sim)) == OK, "create")
    n = C.c_size_t()
    check(lib.decant_simulator_particle_count(sim, C.byref(n)) == OK and n.value == 6 * 12 * 6 * 8, "count")
    st = StepStats()
    check(lib.decant_simulator_stats(sim, C.byref(st)) == STATE, "stats before a step")
    check(lib.decant_simulator_step(sim, 20) == OK, "step")
    check(lib.decant_simulator_stats(sim, C.byref(st)) == OK and st.step == 20, "stats")
    check(sum(1 for level, m in messages if level == LOG_DEBUG and m.startswith("step ")) == 20,
          "one debug line per step reached the Python callback")
    buf = (C.c_float * (3 * n.value))()
    check(lib.decant_simulator_positions(sim, buf, 3 * n.value - 3) == SMALL, "small buffer")
    check("needed" in last_error(ctx), "message names the size")
    check(any(level == LOG_ERROR and "needed" in m for level, m in messages), "the error was logged")
    check(lib.decant_simulator_positions(sim, buf, 3 * n.value) == OK, "positions")
    z = [buf[3 * i + 2] for i in range(n.value)]
    # 0.16: the 0.15 m block plus a splash of 0.4 voxel.
    check(min(z) >= 0.0 and max(z) < 0.16, "dam stays in the box and below its start height")
    check(lib.decant_simulator_step(None, 1) == NULL_ARG, "null handle")
    check(lib.decant_simulator_positions(sim, None, 3 * n.value) == NULL_ARG, "null buffer")
    scene = P()
    check(lib.decant_scene_load_file(ctx, b"/nonexistent.json", C.byref(scene)) == INPUT and not scene.value,
          "missing scene file")
    lib.decant_simulator_destroy(sim)
    lib.decant_context_destroy(ctx)


def scene_test(scene_path, ref):
    ctx = P()
    check(lib.decant_context_create(C.byref(ctx)) == OK, "context")
    check(lib.decant_context_set_threads(ctx, 1) == OK, "one thread, as the CLI reference ran")
    scene = P()
    check(lib.decant_scene_load_file(ctx, scene_path.encode(), C.byref(scene)) == OK, "load " + scene_path)
    if not scene.value:
        print(last_error(ctx), file=sys.stderr)
        return

    # Simulation: the source held still at q_1 for 20 steps, against `decant simulate`.
    sim = P()
    check(lib.decant_simulator_create(ctx, scene, C.byref(sim)) == OK, "simulator of the scene")
    n = C.c_size_t()
    lib.decant_simulator_particle_count(sim, C.byref(n))
    for step in (0, 20):
        if step:
            check(lib.decant_simulator_step(sim, 20) == OK, "20 steps")
        s, t, count, cli = read_dump(os.path.join(ref, "still", "frame_%06d.txt" % step))
        check(s == step and count == n.value, "frame %d: %d particles (API %d)" % (step, count, n.value))
        api = particles(sim, n.value)
        # The same engine on the same model and state, one thread each: bitwise equal.
        worst = max(max(abs(a - b) for a, b in zip(api[i], cli[i])) for i in cli) if cli else 0
        check(api.keys() == cli.keys() and worst == 0.0,
              "frame %d: API and CLI particles differ by up to %g" % (step, worst))
    lib.decant_simulator_destroy(sim)

    # The two initialization passes, against Q_C2 of `decant plan` (trajectory_k02.csv; the
    # passes do not depend on what follows them), with progress.
    calls = []
    progress = PROGRESS_FN(lambda label, done, total, user: calls.append((label.decode(), done, total)))
    o = PlanOptions()
    lib.decant_plan_options_default(C.byref(o))
    o.init_only = 1
    o.progress = progress
    plan = P()
    check(lib.decant_plan_run(ctx, scene, C.byref(o), C.byref(plan)) == OK, "plan init_only: " + last_error(ctx))
    if plan.value:
        rows, dofs, dt = C.c_size_t(), C.c_size_t(), C.c_double()
        lib.decant_plan_trajectory_size(plan, C.byref(rows), C.byref(dofs), C.byref(dt))
        q = (C.c_double * (rows.value * dofs.value))()
        check(lib.decant_plan_trajectory(plan, q, rows.value * dofs.value) == OK, "trajectory")
        names = []
        for d in range(dofs.value):
            name = C.c_char_p()
            lib.decant_plan_joint_name(plan, d, C.byref(name))
            names.append(name.value.decode())
        with open(os.path.join(ref, "plan", "trajectory_k02.csv")) as f:
            header = f.readline().strip().split(",")
            cli = [[float(v) for v in line.split(",")] for line in f if line.strip()]
        check(header == ["time"] + names, "joint names %r vs CSV %r" % (names, header))
        check(len(cli) == rows.value, "rows: API %d, CLI %d" % (rows.value, len(cli)))
        # 17 significant digits in the CSV: the CLI's doubles read back exactly.
        worst = max(abs(cli[r][1 + d] - q[r * dofs.value + d]) for r in range(len(cli)) for d in range(dofs.value))
        check(worst == 0.0, "init trajectory: API and CLI differ by up to %g rad" % worst)
        count = C.c_size_t()
        check(lib.decant_plan_iteration_count(plan, C.byref(count)) == OK and count.value == 2, "two passes")
        it = Iteration()
        check(lib.decant_plan_iteration(plan, 1, C.byref(it)) == OK and it.k == 2 and it.simulated == 0,
              "iteration 2 of an init-only plan is not simulated")
        check(lib.decant_plan_outcome(plan, C.byref(Outcome())) == STATE, "no outcome without a simulation")
        record = C.c_char_p()
        check(lib.decant_plan_record_json(plan, C.byref(record)) == OK, "record")
        doc = json.loads(record.value.decode())
        check(doc["schema"] == "decant.plan/1" and [i["k"] for i in doc["iterations"]] == [1, 2], "record JSON")
        lib.decant_plan_destroy(plan)
    check(len(calls) > 0 and calls[0][0].startswith("initialization"), "progress callback: %r" % calls[:3])
    lib.decant_scene_destroy(scene)
    lib.decant_context_destroy(ctx)


box_test()
if len(sys.argv) == 4:
    scene_test(sys.argv[2], sys.argv[3])
print("%d passed, %d failed" % (passed, failed))
sys.exit(0 if failed == 0 else 1)
