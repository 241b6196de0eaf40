// @file collision_spheres.h
// @brief The spheres B_i that cover the robot and the grasped container (paper §3.2).
#pragma once

#include <Eigen/Core>

#include <utility>
#include <vector>

namespace decant::planner {

class RobotModel;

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
// by one joint, and container spheres against spheres on the tip link.
void build_self_collision_pairs(const RobotModel& model, SphereSet& set);

}  // namespace decant::planner
