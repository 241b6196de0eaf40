// @file urdf_loader.h
// @brief URDF (through urdfdom) -> planner::RobotModel.
//
// Joints: revolute, continuous, prismatic and fixed (floating and planar are refused).
// Limits: position (lower/upper; none for continuous) and velocity. Collision geometry:
// spheres, boxes, cylinders and meshes, each with its origin. Mesh URIs are resolved as
//   package://PKG/REST  -> SEARCH/PKG/REST, SEARCH/REST for each search path, then the
//                          URDF's own folder and its parents (DIR/PKG/REST, DIR/REST);
//   file:///ABS          -> /ABS;
//   relative             -> relative to the URDF's folder.
// A visual mesh that does not resolve is noted (in `warnings`, and one info log line per URDF); a collision
// mesh that does not resolve is an error naming the URDF, the link and the URI.
//
// @code
//   auto model = decant::io::load_urdf("iiwa14_spheres_collision.urdf", opts);
//   decant::planner::RobotData data(model);
//   decant::planner::forward_kinematics(model, data, Eigen::VectorXd::Zero(model.dofs()));
// @endcode
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "planner/robot_model.h"

namespace decant::io {

struct UrdfOptions {
  std::vector<std::filesystem::path> package_paths;  // searched before the URDF's folder
  std::string tip_link;  // end of the planning chain; empty: the leaf with the most
                         // revolute joints above it (fewest prismatic on ties)
};

// Loads `file`. Throws decant::Error naming the file (and the link/joint) on any problem.
// Appends human-readable warnings (unresolved visual meshes, …) to `warnings` if given.
planner::RobotModel load_urdf(const std::filesystem::path& file, const UrdfOptions& options = {},
                              std::vector<std::string>* warnings = nullptr);

// Resolves a URDF mesh URI as described above; std::nullopt if no candidate exists.
std::optional<std::filesystem::path> resolve_mesh_uri(
    std::string_view uri, const std::filesystem::path& urdf_dir,
    const std::vector<std::filesystem::path>& package_paths);

}  // namespace decant::io
