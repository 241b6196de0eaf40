// frame_dump FRAME.vdb: a frame file (io/vdb_frames.h) as text on stdout, for the C and
// Python clients of the C API, which cannot read OpenVDB point grids themselves.
//   line 1: "step time particles"
//   then one line per particle, by id: "id x y z vx vy vz"
// Floats are printed with 9 significant digits, which round-trips float32 exactly
// (strtof / Python's float-to-float32 rounding give the written bits back).
#include <cstdio>
#include <exception>

#include "io/vdb_frames.h"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: frame_dump FRAME.vdb\n");
    return 2;
  }
  try {
    const decant::io::Frame f = decant::io::read_frame(argv[1]);
    std::printf("%d %.17g %zu\n", f.step, f.time, f.position.size());
    for (std::size_t j = 0; j < f.position.size(); ++j)
      std::printf("%lld %.9g %.9g %.9g %.9g %.9g %.9g\n", static_cast<long long>(f.id[j]), f.position[j][0],
                  f.position[j][1], f.position[j][2], f.velocity[j][0], f.velocity[j][1], f.velocity[j][2]);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "frame_dump: %s\n", e.what());
    return 1;
  }
}
