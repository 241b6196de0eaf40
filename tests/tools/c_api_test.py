#!/usr/bin/env python3
"""The C API through the standard library's ctypes (no third-party packages): a small
simulation, results checked, and misuse answered with statuses. argv[1]: libdecant.so."""
import ctypes as C
import sys

lib = C.CDLL(sys.argv[1])
OK, NULL_ARG, INVALID, SMALL, STATE = 0, 1, 2, 3, 4


class BoxParams(C.Structure):
    _fields_ = [("voxel_size", C.c_double), ("step_dt", C.c_double), ("viscosity", C.c_double),
                ("density", C.c_double), ("flip_ratio", C.c_double),
                ("domain_lo", C.c_double * 3), ("domain_hi", C.c_double * 3),
                ("liquid_lo", C.c_double * 3), ("liquid_hi", C.c_double * 3)]


class StepStats(C.Structure):
    _fields_ = [("step", C.c_int), ("time", C.c_double), ("substeps", C.c_int),
                ("active_voxels", C.c_size_t), ("pressure_iterations", C.c_int),
                ("pressure_residual", C.c_double), ("max_speed", C.c_double), ("seconds", C.c_double)]


lib.decant_version.restype = C.c_char_p
lib.decant_last_error.restype = C.c_char_p
lib.decant_last_error.argtypes = [C.c_void_p]
for name in ["decant_context_create", "decant_simulator_create_box", "decant_simulator_step",
             "decant_simulator_particle_count", "decant_simulator_positions",
             "decant_simulator_stats", "decant_box_params_default"]:
    getattr(lib, name).restype = C.c_int
lib.decant_simulator_step.argtypes = [C.c_void_p, C.c_int]
lib.decant_simulator_positions.argtypes = [C.c_void_p, C.POINTER(C.c_float), C.c_size_t]
lib.decant_simulator_particle_count.argtypes = [C.c_void_p, C.POINTER(C.c_size_t)]
lib.decant_simulator_stats.argtypes = [C.c_void_p, C.POINTER(StepStats)]
lib.decant_simulator_create_box.argtypes = [C.c_void_p, C.POINTER(BoxParams), C.POINTER(C.c_void_p)]
lib.decant_simulator_destroy.argtypes = [C.c_void_p]
lib.decant_context_destroy.argtypes = [C.c_void_p]

passed = failed = 0


def check(cond, what):
    global passed, failed
    if cond:
        passed += 1
    else:
        failed += 1
        print("check failed:", what, file=sys.stderr)


check(len(lib.decant_version().decode()) >= 5, "version")
ctx = C.c_void_p()
check(lib.decant_context_create(C.byref(ctx)) == OK, "context")
p = BoxParams()
lib.decant_box_params_default(C.byref(p))
p.voxel_size = 0.025
for a in range(3):
    p.domain_hi[a] = 0.3
p.liquid_hi[0], p.liquid_hi[1], p.liquid_hi[2] = 0.15, 0.3, 0.15
sim = C.c_void_p()
check(lib.decant_simulator_create_box(ctx, C.byref(p), C.byref(sim)) == OK, "create")
n = C.c_size_t()
check(lib.decant_simulator_particle_count(sim, C.byref(n)) == OK and n.value == 6 * 12 * 6 * 8, "count")
st = StepStats()
check(lib.decant_simulator_stats(sim, C.byref(st)) == STATE, "stats before a step")
check(lib.decant_simulator_step(sim, 20) == OK, "step")
check(lib.decant_simulator_stats(sim, C.byref(st)) == OK and st.step == 20, "stats")
buf = (C.c_float * (3 * n.value))()
check(lib.decant_simulator_positions(sim, buf, 3 * n.value - 3) == SMALL, "small buffer")
check(b"needed" in lib.decant_last_error(ctx), "message names the size")
check(lib.decant_simulator_positions(sim, buf, 3 * n.value) == OK, "positions")
z = [buf[3 * i + 2] for i in range(n.value)]
check(min(z) >= 0.0 and max(z) < 0.16, "dam stays in the box and below its start height")
check(lib.decant_simulator_step(None, 1) == NULL_ARG, "null handle")
lib.decant_simulator_destroy(sim)
lib.decant_context_destroy(ctx)
print("%d passed, %d failed" % (passed, failed))
sys.exit(0 if failed == 0 else 1)
