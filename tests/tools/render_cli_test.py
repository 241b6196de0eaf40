#!/usr/bin/python3
"""`decant render DIR` on frames `decant simulate --surface` wrote: every frame becomes a PNG
of the right size that is not blank, and a filmstrip is written.

Usage: render_cli_test.py DECANT FRAMES_DIR OUT_DIR

The PNGs are decoded here with the standard library alone (zlib; the five PNG row
filters), so that the check does not trust decant's own PNG code.
"""
import glob
import json
import os
import shutil
import struct
import subprocess
import sys
import zlib

WIDTH, HEIGHT = 480, 360          # asked for below (small: this script decodes every pixel)
BACKGROUND = (252, 252, 252)      # io::RenderOptions::background


def fail(msg):
    sys.stderr.write("render_cli_test.py: " + msg + "\n")
    sys.exit(1)


def read_png(path):
    """(width, height, rows of (r, g, b) tuples) of an 8-bit RGB or RGBA PNG."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        fail("%s: not a PNG file" % path)
    pos, idat, width = 8, b"", None
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, colour = struct.unpack(">IIBB", body[:10])
            if depth != 8 or colour not in (2, 6):
                fail("%s: bit depth %d colour type %d (expected 8-bit RGB/RGBA)" % (path, depth, colour))
            channels = 4 if colour == 6 else 3
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    if width is None:
        fail("%s: no IHDR chunk" % path)
    raw = zlib.decompress(idat)
    stride = width * channels
    rows, prev = [], bytearray(stride)
    for y in range(height):
        ftype = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - channels] if i >= channels else 0
            b = prev[i]
            c = prev[i - channels] if i >= channels else 0
            if ftype == 1:
                line[i] = (line[i] + a) & 255
            elif ftype == 2:
                line[i] = (line[i] + b) & 255
            elif ftype == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif ftype == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[i] = (line[i] + pred) & 255
        rows.append([tuple(line[x * channels:x * channels + 3]) for x in range(width)])
        prev = line
    return width, height, rows


def check_picture(path, want_w, want_h):
    w, h, rows = read_png(path)
    if (w, h) != (want_w, want_h):
        fail("%s: %dx%d, expected %dx%d" % (path, w, h, want_w, want_h))
    pixels = [p for row in rows for p in row]
    drawn = sum(1 for p in pixels if max(abs(p[k] - BACKGROUND[k]) for k in range(3)) > 8)
    colours = len(set(pixels))
    # Not blank: something covers at least 2% of the picture and it is not one flat fill
    # (particles shaded by speed, outlined solids and text give hundreds of colours).
    if drawn < 0.02 * w * h or colours < 100:
        fail("%s: looks blank (%d of %d pixels drawn, %d colours)" % (path, drawn, w * h, colours))
    return drawn / float(w * h), colours


def main():
    if len(sys.argv) != 4:
        fail("usage: render_cli_test.py DECANT FRAMES_DIR OUT_DIR")
    decant, frames, out = sys.argv[1:]
    shutil.rmtree(out, ignore_errors=True)
    vdbs = sorted(glob.glob(os.path.join(frames, "frame_*.vdb")))
    if len(vdbs) < 2:
        fail("expected frames in %s, found %d" % (frames, len(vdbs)))
    run = subprocess.run([decant, "--quiet", "render", frames, "--out", out, "--width", str(WIDTH),
                          "--height", str(HEIGHT)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, universal_newlines=True)
    if run.returncode != 0:
        fail("decant render exited %d: %s" % (run.returncode, run.stderr))
    summary = json.loads(run.stdout)
    if len(summary["frames"]) != len(vdbs):
        fail("summary lists %d frames, %d frame files" % (len(summary["frames"]), len(vdbs)))
    for vdb in vdbs:
        png = os.path.join(out, os.path.basename(vdb)[:-4] + ".png")
        if not os.path.exists(png):
            fail("missing " + png)
        cover, colours = check_picture(png, WIDTH, HEIGHT)
        print("ok: %s (%.0f%% drawn, %d colours)" % (png, 100 * cover, colours))
    strip = summary["filmstrip"]
    w, h, _ = read_png(strip)
    # Four cells of 400 x 360 (tools/cmd_render.cpp) side by side plus the legend.
    if w < 4 * 400 or h < 360:
        fail("%s: %dx%d, expected at least 1600x360" % (strip, w, h))
    check_picture(strip, w, h)
    print("ok: %s (%dx%d)" % (strip, w, h))


if __name__ == "__main__":
    main()
