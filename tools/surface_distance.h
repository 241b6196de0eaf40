// @file surface_distance.h
// @brief A liquid surface from particles and the mean distance between two such surfaces
//        (`decant converge`, the paper's Figure 12 left), with OpenVDB's own tools.
//
// The surface: tools::ParticlesToLevelSet rasterizes a sphere of radius `radius` around
// every particle into a narrow-band level set of voxel `voxel` (the union of the spheres),
// then tools::volumeToMesh extracts its zero iso-surface. Distances to a surface come from
// tools::ClosestSurfacePoint: the distance to the closest of the surface samples it
// extracts from the level set (one per surface voxel), so a point on the surface itself is
// within about half a voxel of a sample — the floor of every figure here.
#pragma once

#include <openvdb/openvdb.h>

#include <vector>

#include "kernels/vec3.h"

namespace decant::cli {

struct LiquidSurface {
  openvdb::FloatGrid::Ptr grid;              // narrow-band level set (negative inside)
  std::vector<openvdb::Vec3R> vertices;      // volumeToMesh's vertices (world, m)
  std::size_t polygons = 0;                  // its triangles + quads
};

// Requires radius >= 1.5 voxel (ParticlesToLevelSet skips smaller spheres).
LiquidSurface liquid_surface(const std::vector<kernels::Vec3f>& positions, double radius, double voxel);

// Mean over `points` of the distance to the surface of `to`; NaN if either is empty.
double mean_distance_to(const std::vector<openvdb::Vec3R>& points, const LiquidSurface& to);

// ½ (mean distance a → b + mean distance b → a); NaN if either surface is empty.
double symmetric_mean_distance(const LiquidSurface& a, const LiquidSurface& b);

}  // namespace decant::cli
