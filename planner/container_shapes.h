// @file container_shapes.h
// @brief The paper's containers as parametric triangle meshes: a long bottle with a narrow
// neck, a cup with a handle, a target glass and a bowl (§5).
//
// Each is a closed, consistently oriented surface of a solid with real wall thickness,
// open at the top: the wall's cross-section in the (r, z) half-plane is revolved about
// the z axis (the cup's handle is a separate closed tube that overlaps the wall). Frame:
// z up, the base on z = 0, the opening's rim on z = height, centred on the z axis, so
// the known opening centre is (0, 0, height) and the opening points along +z.
// io writes them as ordinary OBJ files (io::write_obj); `decant container --generate`.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "kernels/triangle_mesh.h"

namespace decant::planner {

struct ContainerShapeParams {
  std::string shape = "glass";  // "bottle", "cup", "glass", "bowl", "tank"
  double height = 0.10;         // m, base to rim
  double radius = 0.035;        // m, outer radius: bottle body, cup, glass/bowl at the rim
  double bottom_radius = 0.0;   // m, outer radius at the base; 0: shape default
  double wall = 0.002;          // m, horizontal wall thickness
  double bottom = 0.004;        // m, thickness of the base
  double neck_radius = 0.010;   // m, bottle: inner radius of the neck
  double neck_length = 0.06;    // m, bottle: straight neck below the rim
  double shoulder_length = 0.05;  // m, bottle: taper from body to neck
  double handle_radius = 0.006;   // m, cup: tube radius of the handle
  int segments = 48;            // around the axis
};

// Defaults of a named shape (the paper's sizes): bottle 0.28 m tall, body radius 0.04,
// neck inner radius 0.01; cup 0.10 m, radius 0.04, with handle; glass 0.10 m, radius
// 0.035 at the rim, 0.03 at the base; bowl 0.06 m, radius 0.08 at the rim, 0.045 at the
// base; tank (for simulation-only scenes): a square open box 0.30 × 0.30 × 0.20 m with
// 1 cm walls, built from five overlapping boxes (radius = half the outer width).
// Throws decant::Error for an unknown name (listing the known ones).
ContainerShapeParams default_shape(std::string_view shape);

// The list of known shape names.
const std::vector<std::string>& shape_names();

// Builds the mesh. Throws decant::Error naming the parameter if the parameters are
// inconsistent (e.g. the wall thicker than the radius, a neck wider than the body).
kernels::TriangleMesh make_container(const ContainerShapeParams& params);

// Volume of the cavity below the rim plane (m³), from the same profile — the known answer
// tests compare the analysis against. Excludes the handle (outside the cavity).
double container_cavity_volume(const ContainerShapeParams& params);

}  // namespace decant::planner
