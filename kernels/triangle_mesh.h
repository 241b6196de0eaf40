// @file triangle_mesh.h
// @brief A plain triangle mesh (vertices + index triples) and the defects real meshes have.
//
// No file formats here (io/mesh_loader.h reads OBJ and STL). Units are metres, the frame
// is the mesh's own. Triangles are counter-clockwise seen from outside when the mesh is a
// closed, consistently oriented surface.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <cstddef>
#include <string>
#include <vector>

namespace decant::kernels {

struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<std::array<int, 3>> triangles;

  bool empty() const { return triangles.empty(); }
  Eigen::AlignedBox3d bounds() const;
  // Appends `other` (its indices shifted).
  void append(const TriangleMesh& other);
  // Applies x -> T x to every vertex (flips the triangle order if T mirrors).
  void transform(const Eigen::Isometry3d& T);
  void scale(const Eigen::Vector3d& s);
  // Signed volume by the divergence theorem (positive for a closed outward-oriented mesh).
  double signed_volume() const;
  // Reverses every triangle's orientation.
  void flip();
};

// What is wrong with a mesh, counted after exact-position vertex welding.
struct MeshDefects {
  std::size_t vertices = 0, triangles = 0;
  std::size_t duplicate_vertices = 0;    // vertices at the same position as an earlier one
  std::size_t degenerate_triangles = 0;  // repeated index or (near) zero area
  std::size_t open_edges = 0;            // edges used by exactly one triangle
  std::size_t non_manifold_edges = 0;    // edges used by three or more triangles
  std::size_t inconsistent_edges = 0;    // two triangles traverse the edge the same way
  std::size_t components = 0;            // edge-connected shells

  bool watertight() const { return open_edges == 0 && non_manifold_edges == 0 && triangles > 0; }
  // "810 triangles, 1 shell, watertight" / "864 triangles, 2 shells, 24 open edges, ...".
  std::string describe() const;
};

// Merges vertices at exactly the same position (STL has no shared vertices) and drops
// unused ones; returns how many were merged.
std::size_t weld_vertices(TriangleMesh& mesh);

// Counts the defects of `mesh` (welding a copy first). Degenerate: area below
// (1e-12 · bounding-box diagonal)².
MeshDefects analyse_mesh(const TriangleMesh& mesh);

// Triangles of an axis-aligned box [-size/2, size/2] (12 triangles, outward).
TriangleMesh box_mesh(const Eigen::Vector3d& size);

}  // namespace decant::kernels
