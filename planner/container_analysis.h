// @file container_analysis.h
// @brief A container mesh -> its solid and cavity level sets, its opening (paper §4.1).
//
// The container is analysed upright in its own frame (gravity along −z). Its mesh becomes
// a level set (kernels::mesh_to_level_set; a mesh that is not watertight becomes a thin
// shell, and the report says so), which is voxelized. A watershed (priority flood, in
// integer voxel levels) from the boundary of the padded box gives every empty voxel its
// water level: the lowest height over which liquid there can escape to the outside.
//   - the cavity: empty voxels whose water level is above them (the largest such
//     6-connected basin) — the liquid it holds, bounded by the rim plane (spill level);
//   - the opening: the region of the outside that drains into the cavity, i.e. the empty
//     voxels directly above its top layer; c_O is their centroid, on the rim plane.
// The opening's frame has its origin at c_O and its z axis along +z (out of the opening:
// with gravity along −z the liquid surface, and so the opening, is horizontal).
//
// @code
//   auto mesh = planner::make_container(planner::default_shape("bottle"));
//   planner::ContainerGeometry g = planner::analyse_container(mesh);
//   // g.opening_centre ≈ (0, 0, 0.28); g.cavity: negative inside the bottle's liquid volume
// @endcode
#pragma once

#include <openvdb/openvdb.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <string>

#include "kernels/level_set.h"
#include "kernels/triangle_mesh.h"

namespace decant::planner {

struct ContainerAnalysisOptions {
  double voxel_size = 0.0;            // m; 0: max(1 mm, (bounding-box volume / 4e6)^(1/3))
  double shell_half_thickness = 0.0;  // m, for meshes that are not watertight; 0: one voxel
  std::string name;                   // for messages (e.g. the mesh file)
};

struct ContainerGeometry {
  openvdb::FloatGrid::Ptr solid;    // level set of the walls, container frame, < 0 in material
  openvdb::FloatGrid::Ptr cavity;   // level set of the inner volume below the rim plane, < 0 inside
  Eigen::Vector3d opening_centre = Eigen::Vector3d::Zero();       // c_O, container frame
  Eigen::Isometry3d opening_frame = Eigen::Isometry3d::Identity();  // container <- opening
  double opening_area = 0.0;        // m², of the opening voxels' footprint
  double rim_height = 0.0;          // m, z of the rim plane (spill level)
  double cavity_volume = 0.0;       // m³, of the cavity level set (smoothed Heaviside)
  double voxel_size = 0.0;          // m, of the analysis and both grids
  std::size_t sealed_voxels = 0;    // empty voxels enclosed by the solid (no way out)
  kernels::MeshDefects defects;     // of the input mesh
  bool shell = false;               // the solid was built as a thin shell
  std::string report;               // what the level set construction found and did
  kernels::TriangleMesh mesh;       // the container surface (container frame)
  Eigen::AlignedBox3d bounds;       // of the mesh
};

// Throws decant::Error naming `options.name` if the container has no opening (no region
// of the outside drains into a cavity: closed, or not upright with z up) or is empty.
ContainerGeometry analyse_container(const kernels::TriangleMesh& mesh,
                                    const ContainerAnalysisOptions& options = {});

// Height (container frame) at which the cavity holds `fraction` (0..1] of its volume.
double fill_height(const ContainerGeometry& g, double fraction);
// Volume (m³) of the cavity below height z.
double cavity_volume_below(const ContainerGeometry& g, double z);
// Level set of the cavity below height z: max(cavity, z' − z). The liquid's initial region.
openvdb::FloatGrid::Ptr fill_region(const ContainerGeometry& g, double z);

// The container's solid as the liquid simulation sees it, sampled at the liquid grid's
// voxel size `voxel`: the walls grown by `thickness` on their outer side only — never into
// the cavity, the column above the opening, or above the rim plane — and the real walls
// kept as they are:
//   φ_sim = min(φ_solid, max(d − thickness, −φ_open, z − z_rim)),
// d the unsigned distance to the surface, φ_open the cavity extruded up through the
// opening. Why: Batty's face fractions (kernels/solids.h) sample the solid at the grid's
// nodes, and a wall thinner than a voxel (a 2 mm glass wall on a 4–10 mm liquid grid) falls
// between two nodes and leaks. Growing it outward keeps the cavity, the opening and the
// rim where the container puts them. Throws decant::Error if voxel or thickness is < 0.
std::shared_ptr<const kernels::LevelSet> simulation_solid(const ContainerGeometry& g, double voxel,
                                                          double thickness);

}  // namespace decant::planner
