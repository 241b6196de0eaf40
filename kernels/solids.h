// @file solids.h
// @brief Solid boundaries of the liquid: face fractions for the variational pressure
// (Batty, Bertails & Bridson 2007, "A fast variational framework for accurate solid-fluid
// coupling"), the solids' velocity on the faces, and pushing particles out of solids.
//
// Solids are the domain walls (an axis-aligned box, or none: open space) and any number of
// level sets, each at a rigid pose that moves inside a step (kernels/rigid.h). The solid
// signed distance at x is min(walls(x), min_k phi_k(R_k^T (x - p_k))), negative inside.
#pragma once

#include <Eigen/Geometry>

#include <array>
#include <span>
#include <vector>

#include "kernels/level_set.h"
#include "kernels/rigid.h"
#include "kernels/transfer.h"

namespace decant::kernels {

struct Walls {
  bool enabled = false;  // false: open domain
  Eigen::Vector3d lo = Eigen::Vector3d::Zero(), hi = Eigen::Vector3d::Zero();
  // Distance to the nearest wall, positive inside the box (where the liquid is).
  double phi(const Eigen::Vector3d& x) const;
};

// One solid at one instant: its level set, its pose then, and its rigid velocity.
struct SolidInstance {
  const LevelSet* level_set = nullptr;
  Pose pose;                      // world-from-solid at the instant
  Eigen::Vector3d linear_velocity = Eigen::Vector3d::Zero();
  Eigen::Vector3d angular_velocity = Eigen::Vector3d::Zero();
  Eigen::AlignedBox3d world_bounds;  // conservative world box of the narrow band

  // The solid of `motion` at fraction s of its interval.
  static SolidInstance make(const LevelSet& ls, const RigidMotion& motion, double s);
  Eigen::Vector3d velocity_at(const Eigen::Vector3d& x) const {
    return linear_velocity + angular_velocity.cross(x - pose.translation);
  }
};

struct SolidSet {
  Walls walls;
  std::vector<SolidInstance> solids;
};

// Signed distance of the solids at x (negative inside), the index of the nearest solid
// (-1: walls) and its outward unit normal (zero if unknown: deep inside a level set).
struct SolidSample {
  double phi = 1e30;
  int solid = -1;
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
};
SolidSample sample_solids(const SolidSet& set, const Eigen::Vector3d& x, bool with_normal);

// Fraction of the unit square inside the solid, from the signed distances at its corners
// bl (0,0), br (1,0), tl (0,1), tr (1,1); exact for a linear field (Batty's
// fraction_inside: the square is cut along the zero isoline of the bilinear field).
float fraction_inside(float bl, float br, float tl, float tr);

// Open (liquid-accessible) fraction of every face, 1 - fraction_inside(solid corners),
// from the solid distance sampled at the nodes; and the solid's velocity component at the
// face centre where the fraction is < 1 (0 elsewhere). Resizes to topo.num_cells().
// With `active_only` (the engine's setting) the level-set solids are sampled for the faces
// of active cells only; faces of inactive cells get the walls' fraction alone and
// u_solid 0. No kernel reads those: every face a step reads lies within two voxels of a
// particle's cell, inside the dilation (kernels/sparse_grid.h). false: every cell (the
// reference the tests compare against; on active cells the two are bitwise equal).
// With `active_only`, a solid with zero velocities reads its node values from its level
// set's cache (kernels/solid_node_cache.h) where an earlier call at the same pose and
// spacing sampled them: the same doubles, so the same fractions bit for bit.
void solid_face_fractions(const SparseTopology& topo, double h, const SolidSet& set,
                          FaceArrays& fraction, FaceArrays& u_solid, bool threaded = true,
                          bool active_only = true);

// An upper bound of the speed of the solid's material anywhere in its level set's band
// during `motion` (constant v and w over the interval): |v| + |w| max |x_local| over the
// band's corners, since v + w x (R x_local) is the velocity at x. The CFL limit of a
// substep includes it (engine/simulator.cpp): a wall moving more than a few voxels per
// substep would otherwise pass particles that push-out then sends to the wrong side.
double max_surface_speed(const LevelSet& ls, const RigidMotion& motion);

// Moves every particle with solid distance < margin along the solid normal to distance
// margin, and removes the part of its velocity (relative to the solid) that points into
// the solid. Returns the number of particles that could not be pushed (no normal).
// With `previous` (the positions before advection), a particle is first moved back along
// its path to the last point outside every solid (samples every `step` metres), so that it
// cannot tunnel through a thin wall within one substep; a particle stopped so loses its
// velocity into the solid it hit. The path is walked in each solid's own frame, from
// `previous` relative to the solid at `begin` (the solids at the substep's start; null: the
// same as `set`) to the end position relative to `set`: a wall that moves toward a particle
// is caught like a particle that moves into the wall. Walls are static: their path is the
// world path. `slope_skip` (the default) skips the path samples a level set's slope bound
// (LevelSet::slope) proves outside, and the solids with the same pose at both ends of the
// substep whose world box the path's bounding ball misses: bitwise the same result; false
// samples every one and tests every solid (the reference the tests compare against).
std::size_t push_out_of_solids(const SolidSet& set, double margin, std::span<Vec3f> pos,
                               std::span<Vec3f> vel, bool threaded = true,
                               std::span<const Vec3f> previous = {}, double step = 0,
                               const SolidSet* begin = nullptr, bool slope_skip = true);

}  // namespace decant::kernels
