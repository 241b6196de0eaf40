// @file mesh_level_set.h
// @brief Triangle mesh -> OpenVDB level set (tools::meshToLevelSet), coping with real meshes.
//
// The grid lives in the mesh's own frame: its transform is a uniform scale by the voxel
// size (voxel (i,j,k) centred at (i,j,k)·voxel). Negative inside the solid.
//
// Real meshes are imperfect (../shared/data/README.md). A watertight mesh (no open and no
// non-manifold edge) becomes a signed level set by meshToLevelSet. Otherwise the sign of
// "inside" is not defined by the surface, so by default the mesh is treated as a thin
// wall: φ = unsigned distance − h (h = shell_half_thickness, default one voxel), i.e. a
// solid shell of thickness 2h around every triangle (meshToUnsignedDistanceField). The
// result says which was done and why; with `refuse_defects` such a mesh is an error that
// names the defect instead.
//
// @code
//   kernels::MeshLevelSetOptions opt;
//   opt.voxel_size = 0.002;
//   auto ls = kernels::mesh_to_level_set(mesh, opt);   // ls.grid, ls.report
// @endcode
#pragma once

#include <openvdb/openvdb.h>

#include <string>

#include "kernels/triangle_mesh.h"

namespace decant::kernels {

struct MeshLevelSetOptions {
  double voxel_size = 1e-3;       // metres
  double exterior_width = 3.0;    // narrow band outside the surface, in voxels
  double interior_width = 3.0;    // narrow band inside, in voxels
  double shell_half_thickness = 0.0;  // metres, for meshes that are not watertight; 0: one voxel
  bool refuse_defects = false;    // throw instead of building a shell
};

struct MeshLevelSet {
  openvdb::FloatGrid::Ptr grid;   // level set, world units = the mesh's frame
  MeshDefects defects;
  bool shell = false;             // built as a thin shell (mesh not watertight)
  double shell_half_thickness = 0.0;
  std::string report;             // one line: what was found and what was done
};

// Throws decant::Error for an empty mesh, a non-positive voxel size, or (refuse_defects)
// a mesh that is not watertight — the message names the defect counts.
MeshLevelSet mesh_to_level_set(const TriangleMesh& mesh, const MeshLevelSetOptions& options);

// Unsigned distance to the triangles (metres) within `band` metres of them; beyond it the
// background value `band`. Used for the static-obstacle distance field.
openvdb::FloatGrid::Ptr mesh_to_unsigned_distance(const TriangleMesh& mesh, double voxel_size,
                                                  double band);

}  // namespace decant::kernels
