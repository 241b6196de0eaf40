// @file vdb_distance_field.h
// @brief d(x) of the static obstacles as an OpenVDB unsigned distance grid (pimpl: no
// OpenVDB header here, energies include this).
//
// Built from one triangle mesh in world coordinates (io::Scene::static_obstacles_world())
// by OpenVDB's mesh-to-volume (kernels::mesh_to_unsigned_distance): exact distances at
// voxel centres within `max_distance` of the triangles. Queries interpolate trilinearly;
// gradients are central differences of the interpolant with a one-voxel step. Beyond the
// band: max_distance(), zero gradient. Queries are thread-safe (no shared accessor).
#pragma once

#include <memory>

#include "kernels/triangle_mesh.h"
#include "planner/distance_field.h"

namespace decant::planner {

class VdbDistanceField final : public DistanceField {
 public:
  struct Options {
    double voxel_size = 0.01;    // m
    double max_distance = 0.2;   // m: the band; c_obs margins are far below it
  };
  VdbDistanceField(const kernels::TriangleMesh& world_mesh, const Options& options);
  ~VdbDistanceField() override;
  VdbDistanceField(const VdbDistanceField&) = delete;
  VdbDistanceField& operator=(const VdbDistanceField&) = delete;

  double distance(const Eigen::Vector3d& p, Eigen::Vector3d* gradient = nullptr) const override;
  double max_distance() const override;
  // Trilinear interpolation of 1-Lipschitz samples is √3-Lipschitz (each partial derivative
  // is a convex combination of differences ≤ 1 along its axis), and the value jumps up by
  // at most 1.5 voxels where it is clamped to the band: min(d_a, band − 1.5h) − √3‖p − a‖.
  double lower_bound(const Eigen::Vector3d& a, double d_a, const Eigen::Vector3d& p) const override;
  double voxel_size() const;
  double build_seconds() const;       // wall-clock time of the construction
  std::size_t active_voxels() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace decant::planner
