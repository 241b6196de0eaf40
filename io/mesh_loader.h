// @file mesh_loader.h
// @brief OBJ (tinyobjloader) and STL (ASCII and binary) -> kernels::TriangleMesh, and OBJ out.
//
// Polygons are triangulated, vertices at identical positions are welded (STL shares
// none), and the mesh's defects are counted (kernels::analyse_mesh): real meshes have
// open and non-manifold edges on purpose; the loader reports them, it does not refuse
// them. A file that cannot be read, is not OBJ/STL, or has no faces is an error naming
// the file.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "kernels/triangle_mesh.h"

namespace decant::io {

struct LoadedMesh {
  kernels::TriangleMesh mesh;
  kernels::MeshDefects defects;
  std::vector<std::string> warnings;  // from the parser (e.g. a missing .mtl), one per line
};

// Reads `file` by its extension (.obj, .stl; case-insensitive); `scale` multiplies every
// vertex (URDF <mesh scale>).
LoadedMesh load_mesh(const std::filesystem::path& file,
                     const Eigen::Vector3d& scale = Eigen::Vector3d::Ones());

// A planner::MeshProvider-compatible loader: the mesh at `path` scaled by `scale`.
kernels::TriangleMesh load_mesh_surface(const std::string& path, const Eigen::Vector3d& scale);

// Writes `mesh` as a Wavefront OBJ (v / f lines, 1-based), atomically.
void write_obj(const std::filesystem::path& file, const kernels::TriangleMesh& mesh,
               const std::string& comment = {});

}  // namespace decant::io
