// @file collision_spheres.h
// @brief The spheres B_i that cover the robot and the grasped container (paper §3.2).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "kernels/triangle_mesh.h"

namespace decant::planner {

class RobotModel;
struct CollisionShape;

struct CollisionSphere {
  int link = 0;                                     // rigidly attached to this link
  Eigen::Vector3d centre = Eigen::Vector3d::Zero(); // in the link's frame
  double radius = 0.0;                              // metres
  bool container = false;                           // part of the grasped source container
};

struct SphereSet {
  std::vector<CollisionSphere> spheres;
  // Pairs (i, j), i < j, that are checked for self-collision: every pair except those
  // that touch by construction (same link, adjacent links, the container and the tip
  // link). Built by build_self_collision_pairs.
  std::vector<std::pair<int, int>> self_pairs;
};

// Fills set.self_pairs from set.spheres: excludes pairs on the same link, on links joined
// by one joint, and container spheres against spheres on the tip link. Also excludes the
// links (and the container) whose spheres overlap in every one of 256 random
// configurations within the limits (fixed seed): they touch by construction (on the
// iiwa14, links 5 and 7 across joint 6).
void build_self_collision_pairs(const RobotModel& model, SphereSet& set);

// --- fitting -------------------------------------------------------------------------------
// Spheres that cover a surface: samples the triangles on a grid of spacing <= `spacing`,
// cuts the samples into up to `max_count` slabs along their principal axis (about one
// slab per cross-section diameter) and gives each slab the sphere around its samples'
// bounding-box centre whose radius reaches every sample plus `spacing` — so that every
// point of the surface is inside a sphere. Centres in the mesh's frame, `link` as given.
std::vector<CollisionSphere> fit_spheres(const kernels::TriangleMesh& surface, int link,
                                         int max_count, double spacing = 0.005);

// Reads a collision mesh (io supplies it: io::mesh_provider()); scale is the URDF's.
using MeshProvider =
    std::function<kernels::TriangleMesh(const std::string& path, const Eigen::Vector3d& scale)>;

// The robot's spheres: a link's URDF spheres are used as they are; its boxes, cylinders
// and meshes are fitted (fit_spheres, at most max_per_link for the link altogether).
// `meshes` may be empty if no link has mesh collision geometry (else decant::Error).
// `report` (optional) receives one line per link: what it had and how many spheres.
SphereSet robot_spheres(const RobotModel& model, int max_per_link, const MeshProvider& meshes,
                        std::vector<std::string>* report = nullptr);

// Spheres of the grasped container (container = true, on the tip link): fitted to its
// surface (container frame) and moved into the tip frame by tip_T_container.
std::vector<CollisionSphere> container_spheres(const kernels::TriangleMesh& surface,
                                               const Eigen::Isometry3d& tip_T_container,
                                               int tip_link, int max_count = 8);

// The collision shape as a triangle mesh in the link frame (spheres, boxes, cylinders
// tessellated with vertices on the surface; meshes through `meshes`).
kernels::TriangleMesh shape_mesh(const CollisionShape& shape, const MeshProvider& meshes);

}  // namespace decant::planner
