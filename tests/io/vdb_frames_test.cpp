#include "io/vdb_frames.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <random>

#include <openvdb/tools/LevelSetSphere.h>

#include "kernels/error.h"
#include "tests/temp_dir.h"

namespace fs = std::filesystem;
using namespace decant::io;

namespace {

struct Particles {
  std::vector<Vec3f> p, v;
  std::vector<std::int64_t> id;
  FrameParticles view() const { return {p, v, id}; }
};

// n particles in a box around the origin (negative coordinates too), ids shuffled and
// sparse (multiples of 7 plus a large offset) so that order and value both matter.
Particles random_particles(int n, unsigned seed = 1) {
  Particles out;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-0.13f, 0.21f);
  for (int i = 0; i < n; ++i) {
    out.p.push_back({u(rng), u(rng) * 0.5f, u(rng) + 0.3f});
    out.v.push_back({u(rng) * 3, u(rng), -u(rng) * 9.81f});
    out.id.push_back(std::int64_t(7) * i + (std::int64_t(1) << 40));
  }
  std::vector<int> perm(n);
  std::iota(perm.begin(), perm.end(), 0);
  std::shuffle(perm.begin(), perm.end(), rng);
  Particles shuffled = out;
  for (int i = 0; i < n; ++i) {
    shuffled.p[i] = out.p[perm[i]];
    shuffled.v[i] = out.v[perm[i]];
    shuffled.id[i] = out.id[perm[i]];
  }
  return shuffled;
}

// A closed box mesh [-a, a]^3, outward triangles.
void box_mesh(float a, std::vector<Vec3f>& v, std::vector<Triangle>& t) {
  v.clear();
  for (int i = 0; i < 8; ++i) v.push_back({i & 1 ? a : -a, i & 2 ? a : -a, i & 4 ? a : -a});
  t = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
       {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
}

void bounds(const Particles& ps, std::array<double, 3>& lo, std::array<double, 3>& hi) {
  lo = {1e30, 1e30, 1e30};
  hi = {-1e30, -1e30, -1e30};
  for (const Vec3f& q : ps.p)
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], double(q[k]));
      hi[k] = std::max(hi[k], double(q[k]));
    }
}

std::string run(const std::string& cmd, int& status) {
  std::string out;
  FILE* f = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!f) {
    status = -1;
    return out;
  }
  char buf[4096];
  std::size_t k;
  while ((k = std::fread(buf, 1, sizeof buf, f)) > 0) out.append(buf, k);
  status = ::pclose(f);
  return out;
}

}  // namespace

// Positions must come back bit for bit: the points grid's voxel size is a power of two
// (0.01 -> 2^-7), so OpenVDB's voxel-local offsets are exact (see vdb_frames.cpp).
TEST(VdbFrames, RoundTripIsBitwiseAndKeepsMetadata) {
  const decant::test::TempDir tmp("vdb_roundtrip");
  const fs::path& d = tmp.path();
  const Particles ps = random_particles(5000);
  std::vector<Vec3f> bv;
  std::vector<Triangle> bt;
  box_mesh(0.05f, bv, bt);
  const std::vector<FrameSolid> solids = {{"glass", bv, bt, {1, 0, 0, 0.3, 0, 1, 0, -0.1, 0, 0, 1, 0.05, 0, 0, 0, 1}}};
  const std::vector<FrameSphere> spheres = {{{0.1f, 0.2f, 0.3f}, 0.04f}, {{-0.1f, 0.0f, 0.5f}, 0.02f}};
  FrameData f;
  f.step = 123;
  f.time = 0.615;
  f.particles = ps.view();
  f.solids = solids;
  f.spheres = spheres;
  const fs::path path = frame_path(d, f.step);
  EXPECT_EQ(path.filename(), "frame_000123.vdb");
  write_frame(path, f, {.voxel_size = 0.01, .surface = true});

  const Frame r = read_frame(path);
  EXPECT_EQ(r.step, 123);
  EXPECT_EQ(r.time, 0.615);
  EXPECT_EQ(r.voxel_size, 0.01);
  ASSERT_EQ(r.id.size(), ps.id.size());
  ASSERT_EQ(r.position.size(), ps.p.size());
  ASSERT_EQ(r.velocity.size(), ps.v.size());
  // The reader returns particles sorted by id; compare with the input sorted the same way.
  std::vector<std::size_t> order(ps.id.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::sort(order.begin(), order.end(), [&](auto a, auto b) { return ps.id[a] < ps.id[b]; });
  int mismatches = 0;
  for (std::size_t i = 0; i < order.size(); ++i) {
    const std::size_t j = order[i];
    mismatches += r.id[i] != ps.id[j];
    mismatches += std::memcmp(r.position[i].data(), ps.p[j].data(), sizeof(Vec3f)) != 0;
    mismatches += std::memcmp(r.velocity[i].data(), ps.v[j].data(), sizeof(Vec3f)) != 0;
  }
  EXPECT_EQ(mismatches, 0);
  std::array<double, 3> lo, hi;
  bounds(ps, lo, hi);
  EXPECT_EQ(r.bounds_min, lo);
  EXPECT_EQ(r.bounds_max, hi);
  EXPECT_TRUE(r.has_surface);
  EXPECT_EQ(r.solid_names, std::vector<std::string>{"glass"});
  EXPECT_TRUE(r.solids.empty());  // meshes only on request
  ASSERT_EQ(r.spheres.size(), 2u);
  std::vector<FrameSphere> sp = r.spheres;
  std::sort(sp.begin(), sp.end(), [](auto& a, auto& b) { return a.radius < b.radius; });
  EXPECT_EQ(sp[1].centre, spheres[0].centre);  // also power-of-two voxels: exact
  EXPECT_EQ(sp[1].radius, spheres[0].radius);
  EXPECT_EQ(sp[0].centre, spheres[1].centre);
}

TEST(VdbFrames, SolidLevelSetSitsAtItsPose) {
  const decant::test::TempDir tmp("vdb_solid");
  const fs::path& d = tmp.path();
  std::vector<Vec3f> bv;
  std::vector<Triangle> bt;
  box_mesh(0.05f, bv, bt);
  // Rotated 90 degrees about z, then moved to (0.3, -0.1, 0.05).
  const Mat4 pose = {0, -1, 0, 0.3, 1, 0, 0, -0.1, 0, 0, 1, 0.05, 0, 0, 0, 1};
  const std::vector<FrameSolid> solids = {{"box", bv, bt, pose}};
  const Particles ps = random_particles(10);
  FrameData f;
  f.particles = ps.view();
  f.solids = solids;
  write_frame(frame_path(d, 0), f, {.voxel_size = 0.005});
  const Frame r = read_frame(frame_path(d, 0), {.solid_meshes = true});
  ASSERT_EQ(r.solids.size(), 1u);
  const FrameMesh& m = r.solids[0];
  EXPECT_EQ(m.name, "box");
  ASSERT_FALSE(m.vertices.empty());
  ASSERT_FALSE(m.triangles.empty());
  // The zero crossing of a box's level set lies within one voxel (5 mm) of its faces.
  std::array<float, 3> lo{1e9f, 1e9f, 1e9f}, hi{-1e9f, -1e9f, -1e9f};
  for (const Vec3f& q : m.vertices)
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], q[k]);
      hi[k] = std::max(hi[k], q[k]);
    }
  const std::array<float, 3> c = {0.3f, -0.1f, 0.05f};
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(lo[k], c[k] - 0.05f, 0.005f) << "axis " << k;
    EXPECT_NEAR(hi[k], c[k] + 0.05f, 0.005f) << "axis " << k;
  }
}

TEST(VdbFrames, EmptyFrameRoundTrips) {
  const decant::test::TempDir tmp("vdb_empty");
  const fs::path& d = tmp.path();
  FrameData f;
  f.step = 7;
  write_frame(frame_path(d, 7), f, {.surface = true});
  const Frame r = read_frame(frame_path(d, 7));
  EXPECT_EQ(r.step, 7);
  EXPECT_TRUE(r.id.empty());
  EXPECT_FALSE(r.has_surface);  // no particles: no surface grid
}

TEST(VdbFrames, ErrorsNameTheFile) {
  const decant::test::TempDir tmp("vdb_errors");
  const fs::path& d = tmp.path();
  const Particles ps = random_particles(4);
  FrameData f;
  f.particles = {ps.p, std::span<const Vec3f>(ps.v).first(3), ps.id};
  try {
    write_frame(d / "bad.vdb", f);
    FAIL() << "expected decant::Error";
  } catch (const decant::Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.vdb"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(d / "bad.vdb"));
  f.particles = ps.view();
  const std::vector<FrameSolid> reserved = {{"liquid", {}, {}}};
  f.solids = reserved;
  EXPECT_THROW(write_frame(d / "bad.vdb", f), decant::Error);

  try {
    read_frame(d / "missing.vdb");
    FAIL() << "expected decant::Error";
  } catch (const decant::Error& e) {
    EXPECT_NE(std::string(e.what()).find("missing.vdb"), std::string::npos) << e.what();
  }
  std::ofstream(d / "junk.vdb") << "not a vdb file";
  try {
    read_frame(d / "junk.vdb");
    FAIL() << "expected decant::Error";
  } catch (const decant::Error& e) {
    EXPECT_NE(std::string(e.what()).find("junk.vdb"), std::string::npos) << e.what();
  }
}

TEST(VdbFrames, ListsFramesInStepOrder) {
  const decant::test::TempDir tmp("vdb_list");
  const fs::path& d = tmp.path();
  FrameData f;
  for (int step : {20, 3, 100}) {
    f.step = step;
    write_frame(frame_path(d, step), f);
  }
  std::ofstream(d / "notes.txt") << "x";
  const auto files = list_frames(d);
  ASSERT_EQ(files.size(), 3u);
  EXPECT_EQ(files[0].step, 3);
  EXPECT_EQ(files[1].step, 20);
  EXPECT_EQ(files[2].step, 100);
  EXPECT_EQ(files[2].path.filename(), "frame_000100.vdb");
  EXPECT_THROW(list_frames(d / "nope"), decant::Error);
}

// libopenvdb-tools' vdb_print reads the file and lists every grid.
TEST(VdbFrames, VdbPrintReadsTheFile) {
  if (!fs::exists("/usr/bin/vdb_print")) GTEST_SKIP() << "/usr/bin/vdb_print missing (apt-get install libopenvdb-tools)";
  const decant::test::TempDir tmp("vdb_vdbprint");
  const fs::path& d = tmp.path();
  const Particles ps = random_particles(300);
  FrameData f;
  f.particles = ps.view();
  write_frame(frame_path(d, 1), f, {.surface = true});
  int status = 0;
  const std::string out = run("/usr/bin/vdb_print -l " + frame_path(d, 1).string(), status);
  EXPECT_EQ(status, 0) << out;
  for (const char* name : {"liquid", "particle_count", "surface"})
    EXPECT_NE(out.find(name), std::string::npos) << name << " not in:\n" << out;
  EXPECT_NE(out.find("300"), std::string::npos) << out;  // the particle_count metadata
}

// Frames read back by a reader written by others: Debian's python3-openvdb. It cannot load
// point grids, so tests/io/read_frame.py checks the metadata, the particle_count grid and
// the surface level set against the count and bounds computed here (see the script).
TEST(VdbFrames, Python3OpenvdbReadsCountAndBounds) {
  if (!fs::exists("/usr/bin/python3")) GTEST_SKIP() << "/usr/bin/python3 missing";
  int status = 0;
  const std::string probe = run("/usr/bin/python3 -c 'import pyopenvdb'", status);
  if (status != 0) GTEST_SKIP() << "python3-openvdb missing (apt-get install python3-openvdb): " << probe;
  const decant::test::TempDir tmp("vdb_python");
  const fs::path& d = tmp.path();
  const Particles ps = random_particles(4000, 3);
  FrameData f;
  f.step = 40;
  f.time = 0.2;
  f.particles = ps.view();
  write_frame(frame_path(d, 40), f, {.voxel_size = 0.01, .surface = true});
  std::array<double, 3> lo, hi;
  bounds(ps, lo, hi);
  char args[512];
  std::snprintf(args, sizeof args, " %zu %.17g %.17g %.17g %.17g %.17g %.17g", ps.p.size(), lo[0], lo[1], lo[2],
                hi[0], hi[1], hi[2]);
  const std::string cmd = "/usr/bin/python3 " DECANT_SOURCE_DIR "/tests/io/read_frame.py " +
                          frame_path(d, 40).string() + args;
  const std::string out = run(cmd, status);
  EXPECT_EQ(status, 0) << cmd << "\n" << out;
  EXPECT_NE(out.find("surface checked"), std::string::npos) << out;
  std::printf("%s", out.c_str());
  // And the script can fail: a wrong count is caught.
  const std::string wrong = "/usr/bin/python3 " DECANT_SOURCE_DIR "/tests/io/read_frame.py " +
                            frame_path(d, 40).string() + " 3999" + std::string(args).substr(5);
  run(wrong, status);
  EXPECT_NE(status, 0) << wrong;
}

// A solid handed over as the engine's own level set (a sphere of radius 3 cm in its frame)
// is written at its pose without re-voxelizing; its mesh comes back centred at the pose.
TEST(VdbFrames, SolidGivenAsLevelSetIsPlacedByItsPose) {
  openvdb::initialize();
  const decant::test::TempDir tmp("vdb_levelset");
  const fs::path& d = tmp.path();
  auto sphere = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(0.03f, openvdb::Vec3f(0, 0, 0), 0.002f);
  std::vector<FrameSolid> solids(1);
  solids[0].name = "ball";
  solids[0].pose = {1, 0, 0, -0.2, 0, 1, 0, 0.1, 0, 0, 1, 0.4, 0, 0, 0, 1};
  solids[0].level_set = sphere;
  FrameData f;
  f.solids = solids;
  write_frame(frame_path(d, 2), f);
  const Frame r = read_frame(frame_path(d, 2), {.solid_meshes = true});
  ASSERT_EQ(r.solids.size(), 1u);
  double c[3] = {0, 0, 0};
  float lo = 1e9f, hi = -1e9f;
  for (const Vec3f& q : r.solids[0].vertices) {
    for (int k = 0; k < 3; ++k) c[k] += q[k] / r.solids[0].vertices.size();
    lo = std::min(lo, q[0]);
    hi = std::max(hi, q[0]);
  }
  EXPECT_NEAR(c[0], -0.2, 0.002);  // one voxel
  EXPECT_NEAR(c[1], 0.1, 0.002);
  EXPECT_NEAR(c[2], 0.4, 0.002);
  EXPECT_NEAR(hi - lo, 0.06, 0.004);
  EXPECT_NEAR(sphere->transform().voxelSize()[0], 0.002, 1e-9);  // the caller's grid is untouched
  EXPECT_TRUE(sphere->transform().isLinear());
  EXPECT_NEAR(sphere->transform().indexToWorld(openvdb::Vec3d(0, 0, 0))[0], 0.0, 1e-12);
}
