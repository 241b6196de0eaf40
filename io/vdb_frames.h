// @file vdb_frames.h
// @brief One frame of a pass as one OpenVDB file, readable by any OpenVDB tool
//        (vdb_print, Houdini, Blender), and read back by `decant render`.
//
// File layout (all grids share nothing; each has its own transform):
//   "liquid"          PointDataGrid: the particles. Attributes "P" (position, float32,
//                     uncompressed), "v" (velocity, Vec3f, m/s) and "id" (int64, the stable
//                     particle id of the pass). Its voxel size is `voxel_size` rounded down
//                     to a power of two, so that positions round-trip bitwise.
//   "particle_count"  FloatGrid (optional, default on): the number of particles nearest each
//                     voxel centre of size `voxel_size`. A plain grid every OpenVDB binding
//                     can load (python3-openvdb cannot load point grids), e.g. to check
//                     count and bounds, or to show the liquid as a volume in Blender.
//   "surface"         FloatGrid level set (optional): the liquid surface, particles as
//                     spheres of `surface_radius` (tools::ParticlesToLevelSet).
//   <solid name>      FloatGrid level set per solid: its mesh voxelized in its own frame;
//                     the pose is the grid's transform (an affine map), so the grid sits
//                     where the solid is in the world.
//   "robot_spheres"   PointDataGrid (only if spheres are given): the robot's collision
//                     spheres, radius in the float attribute "pscale" (Houdini's name).
// Metadata, in the file and on "liquid": "decant_frame_version" (int32, 1), "step"
// (int32), "time" (double, s), "particle_count" (int64), "bounds_min" / "bounds_max"
// (vec3d, m; the particles' box, both 0 if there are none), "voxel_size" (double).
// Every grid also carries "decant_role": "particles", "particle_count", "surface", "solid"
// or "robot_spheres".
//
// Files are named DIR/frame_<step, 6 digits>.vdb (frame_path) and written atomically.
//
// @code
//   decant::io::FrameData f;
//   f.step = 120; f.time = 0.5;
//   f.particles = {positions, velocities, ids};  // spans over the caller's arrays
//   decant::io::write_frame(decant::io::frame_path("out", f.step), f, {.voxel_size = 0.01});
//   decant::io::Frame back = decant::io::read_frame(decant::io::frame_path("out", 120));
// @endcode
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <openvdb/version.h>  // light: only to name openvdb::GridBase below

namespace openvdb {
OPENVDB_USE_VERSION_NAMESPACE
namespace OPENVDB_VERSION_NAME {
class GridBase;
}
}  // namespace openvdb

namespace decant::io {

using Vec3f = std::array<float, 3>;
using Mat4 = std::array<double, 16>;           // row-major, p_world = M * [p; 1] (render.h)
using Triangle = std::array<std::int32_t, 3>;

struct FrameParticles {
  std::span<const Vec3f> position{};           // m
  std::span<const Vec3f> velocity{};           // m/s, same length
  std::span<const std::int64_t> id{};          // same length
};

// A solid (container) in its own frame, placed by `pose`: either a triangle mesh (closed;
// voxelized with tools::meshToLevelSet at solid_voxel_size, every call) or, if `level_set`
// is set, an openvdb::FloatGrid level set already in the solid's frame (the engine's; its
// tree is shared, not copied, and only the written grid's transform gets the pose).
struct FrameSolid {
  std::string name{};                          // grid name; not a reserved name above
  std::span<const Vec3f> vertices{};
  std::span<const Triangle> triangles{};
  Mat4 pose{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  std::shared_ptr<const openvdb::GridBase> level_set{};  // optional; must be a FloatGrid
};

struct FrameSphere {
  Vec3f centre;
  float radius;
};

struct FrameData {
  int step = 0;
  double time = 0;
  FrameParticles particles;
  std::span<const FrameSolid> solids;
  std::span<const FrameSphere> spheres;        // robot collision spheres, world frame
};

struct FrameWriteOptions {
  double voxel_size = 0.01;       // m: the simulation's voxel size
  bool count_grid = true;         // write "particle_count"
  bool surface = false;           // write "surface"
  double surface_radius = 0;      // m; 0: voxel_size
  double surface_voxel_size = 0;  // m; 0: surface_radius / 2 (must be <= radius / 1.5)
  double solid_voxel_size = 0;    // m; 0: voxel_size
  double half_width = 3;          // level-set narrow band, voxels
};

// Writes `frame` to `path` atomically. Throws decant::Error if the arrays differ in length,
// a value is not finite, a solid has a reserved or duplicate name, or the file cannot be
// written (the message names the path).
void write_frame(const std::filesystem::path& path, const FrameData& frame,
                 const FrameWriteOptions& options = {});

struct FrameMesh {  // a level set turned back into triangles, world frame
  std::string name;
  std::vector<Vec3f> vertices;
  std::vector<Triangle> triangles;
};

struct Frame {
  int step = 0;
  double time = 0;
  double voxel_size = 0;
  // Sorted by id (the file stores particles voxel by voxel).
  std::vector<Vec3f> position, velocity;
  std::vector<std::int64_t> id;
  std::array<double, 3> bounds_min{}, bounds_max{};  // from the metadata
  std::vector<FrameSphere> spheres;
  std::vector<std::string> solid_names;
  std::vector<FrameMesh> solids;  // only with ReadOptions::solid_meshes
  bool has_surface = false;
};

struct FrameReadOptions {
  bool solid_meshes = false;  // turn solid level sets into meshes (tools::volumeToMesh)
};

// Reads what write_frame writes. Throws decant::Error naming the file if it is missing, not
// an OpenVDB file, has no "liquid" points grid, or lacks "v" or "id".
Frame read_frame(const std::filesystem::path& path, const FrameReadOptions& options = {});

// DIR/frame_000123.vdb
std::filesystem::path frame_path(const std::filesystem::path& dir, int step);

struct FrameFile {
  int step;
  std::filesystem::path path;
};
// The frame files in `dir` (names as frame_path makes them), in step order. Throws
// decant::Error if `dir` is not a directory.
std::vector<FrameFile> list_frames(const std::filesystem::path& dir);

}  // namespace decant::io
