#!/usr/bin/env python3
"""Plan a pour through libdecant.so with the standard library's ctypes (no third-party
packages): load a scene, run Algorithm 1 with a progress line and Ctrl-C as the cancel
flag, print the outcome and the first rows of the trajectory.

  python3 tools/examples/plan_pour.py build/tools/libdecant.so tests/data/scenes/small_pour.json [ITERATIONS]

ITERATIONS: refinement iterations (default 0: the initialization and one simulated pass).
"""
import ctypes as C
import signal
import sys

if len(sys.argv) < 3:
    sys.exit(__doc__)
lib = C.CDLL(sys.argv[1])
P = C.c_void_p
PROGRESS = C.CFUNCTYPE(None, C.c_char_p, C.c_long, C.c_long, C.c_void_p)
LOG = C.CFUNCTYPE(None, C.c_int, C.c_char_p, C.c_void_p)


class PlanOptions(C.Structure):  # decant_plan_options
    _fields_ = [("init_only", C.c_int), ("max_iterations", C.c_int), ("cancel", C.POINTER(C.c_int)),
                ("progress", PROGRESS), ("user", C.c_void_p)]


class Outcome(C.Structure):  # decant_outcome
    _fields_ = [("in_target", C.c_double), ("in_source", C.c_double), ("spilled", C.c_double),
                ("particles", C.c_size_t)]


lib.decant_last_error.restype = C.c_char_p
lib.decant_last_error.argtypes = [P]
lib.decant_status_string.restype = C.c_char_p
lib.decant_context_create.argtypes = [C.POINTER(P)]
lib.decant_context_set_log.argtypes = [P, LOG, C.c_int, P]
lib.decant_scene_load_file.argtypes = [P, C.c_char_p, C.POINTER(P)]
lib.decant_plan_options_default.argtypes = [C.POINTER(PlanOptions)]
lib.decant_plan_run.argtypes = [P, P, C.POINTER(PlanOptions), C.POINTER(P)]
lib.decant_plan_outcome.argtypes = [P, C.POINTER(Outcome)]
lib.decant_plan_trajectory_size.argtypes = [P, C.POINTER(C.c_size_t), C.POINTER(C.c_size_t), C.POINTER(C.c_double)]
lib.decant_plan_trajectory.argtypes = [P, C.POINTER(C.c_double), C.c_size_t]
lib.decant_plan_joint_name.argtypes = [P, C.c_size_t, C.POINTER(C.c_char_p)]
for name in ("decant_plan_destroy", "decant_scene_destroy", "decant_context_destroy"):
    getattr(lib, name).argtypes = [P]


def check(status, ctx, what):
    if status != 0:
        sys.exit("%s: %s: %s" % (what, lib.decant_status_string(status).decode(), lib.decant_last_error(ctx).decode()))


ctx, scene, plan = P(), P(), P()
check(lib.decant_context_create(C.byref(ctx)), ctx, "context")
log = LOG(lambda level, msg, user: print("[decant]", msg.decode(), file=sys.stderr))
lib.decant_context_set_log(ctx, log, 2, None)  # INFO and above
check(lib.decant_scene_load_file(ctx, sys.argv[2].encode(), C.byref(scene)), ctx, "scene")

cancel = C.c_int(0)
signal.signal(signal.SIGINT, lambda *_: setattr(cancel, "value", 1))  # Ctrl-C: stop within one step
progress = PROGRESS(lambda label, done, total, user: print(
    "\r%-40s %4d/%d" % (label.decode(), done, total), end="", file=sys.stderr, flush=True))
o = PlanOptions()
lib.decant_plan_options_default(C.byref(o))
o.max_iterations = int(sys.argv[3]) if len(sys.argv) > 3 else 0
o.cancel = C.pointer(cancel)
o.progress = progress
status = lib.decant_plan_run(ctx, scene, C.byref(o), C.byref(plan))
print(file=sys.stderr)
if not plan.value:
    check(status, ctx, "plan")
if status != 0:  # infeasible or cancelled: what was completed can still be read
    print("plan:", lib.decant_status_string(status).decode(), "-", lib.decant_last_error(ctx).decode())
out = Outcome()
if lib.decant_plan_outcome(plan, C.byref(out)) == 0:
    print("in target %.1f%%, in source %.1f%%, spilled %.1f%% of %d particles"
          % (100 * out.in_target, 100 * out.in_source, 100 * out.spilled, out.particles))
rows, dofs, dt = C.c_size_t(), C.c_size_t(), C.c_double()
lib.decant_plan_trajectory_size(plan, C.byref(rows), C.byref(dofs), C.byref(dt))
q = (C.c_double * (rows.value * dofs.value))()
lib.decant_plan_trajectory(plan, q, len(q))
names = []
for d in range(dofs.value):
    n = C.c_char_p()
    lib.decant_plan_joint_name(plan, d, C.byref(n))
    names.append(n.value.decode())
print("time," + ",".join(names))
for r in range(min(rows.value, 3)):
    print("%.2f," % (r * dt.value) + ",".join("%.4f" % q[r * dofs.value + d] for d in range(dofs.value)))
lib.decant_plan_destroy(plan)
lib.decant_scene_destroy(scene)
lib.decant_context_destroy(ctx)
