#!/usr/bin/python3
"""Reads a decant frame file with Debian's python3-openvdb (module pyopenvdb) and checks
particle count and bounds.

Usage: /usr/bin/python3 read_frame.py FRAME.vdb COUNT XMIN YMIN ZMIN XMAX YMAX ZMAX

Why not the points themselves: python3-openvdb (10.0) binds FloatGrid, BoolGrid and
Vec3SGrid only and cannot load the "liquid" PointDataGrid. So this reader checks what it can
load, and checks it against numbers the C++ test computed from the particles it wrote
(passed on the command line, not read from the file):
  1. the file-level metadata "particle_count", "bounds_min", "bounds_max" (as written);
  2. the "particle_count" FloatGrid (particles binned to the voxels nearest them): its
     values must sum to COUNT, and its active voxels' box, widened by half a voxel, must
     hold the particle bounds and exceed them by at most half a voxel on each side;
  3. the "surface" level set (if present): the box of its narrow band must hold the
     particle bounds widened by the sphere radius, and exceed them by no more than the
     radius plus the band (half-width + 1 voxels).
Exit code 0 if every check passes; otherwise a message on stderr naming the check.
"""
import sys

import pyopenvdb as vdb


def fail(msg):
    sys.stderr.write("read_frame.py: " + msg + "\n")
    sys.exit(1)


def world_box(grid):
    (i0, j0, k0), (i1, j1, k1) = grid.evalActiveVoxelBoundingBox()
    lo = grid.transform.indexToWorld((i0, j0, k0))
    hi = grid.transform.indexToWorld((i1, j1, k1))
    return lo, hi


def main():
    if len(sys.argv) != 9:
        fail("usage: read_frame.py FRAME.vdb COUNT XMIN YMIN ZMIN XMAX YMAX ZMAX")
    path = sys.argv[1]
    count = int(sys.argv[2])
    lo = [float(v) for v in sys.argv[3:6]]
    hi = [float(v) for v in sys.argv[6:9]]

    meta = vdb.readMetadata(path)
    if meta.get("particle_count") != count:
        fail("metadata particle_count %r != %d" % (meta.get("particle_count"), count))
    for key, want in (("bounds_min", lo), ("bounds_max", hi)):
        got = meta.get(key)
        if got is None or any(abs(g - w) > 1e-6 for g, w in zip(got, want)):
            fail("metadata %s %r != %r" % (key, got, want))
    h = meta.get("voxel_size")

    grid = vdb.read(path, "particle_count")
    total = 0.0
    for item in grid.iterOnValues():
        total += item["value"] * item["count"]
    if abs(total - count) > 0.5:
        fail("particle_count grid sums to %g, expected %d" % (total, count))
    if count > 0:
        blo, bhi = world_box(grid)
        eps = 1e-6
        for k in range(3):
            # Voxel centres nearest the extreme particles: within half a voxel of them.
            if abs(blo[k] - lo[k]) > 0.5 * h + eps or abs(bhi[k] - hi[k]) > 0.5 * h + eps:
                fail("particle_count box %r..%r does not match bounds %r..%r (voxel %g)" % (blo, bhi, lo, hi, h))

    try:
        surface = vdb.read(path, "surface")
    except Exception:  # no surface in this frame: nothing more to check
        surface = None
    if surface is not None and count > 0:
        r = surface.metadata["radius"]
        sv = surface.transform.voxelSize()[0]
        band = (vdb.LEVEL_SET_HALF_WIDTH + 1) * sv
        slo, shi = world_box(surface)
        for k in range(3):
            if slo[k] > lo[k] - r + sv or shi[k] < hi[k] + r - sv:
                fail("surface box %r..%r does not hold the particles %r..%r widened by r=%g" % (slo, shi, lo, hi, r))
            if slo[k] < lo[k] - r - band or shi[k] > hi[k] + r + band:
                fail("surface box %r..%r exceeds the particles %r..%r by more than r + band" % (slo, shi, lo, hi))
    print("ok: %d particles, bounds %r..%r%s" % (count, lo, hi, ", surface checked" if surface else ""))


if __name__ == "__main__":
    main()
