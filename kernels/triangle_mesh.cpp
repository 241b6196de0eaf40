// Triangle mesh helpers and defect analysis (see triangle_mesh.h).
#include "kernels/triangle_mesh.h"

#include <algorithm>
#include <map>
#include <numeric>
#include <sstream>
#include <tuple>
#include <unordered_map>

namespace decant::kernels {

Eigen::AlignedBox3d TriangleMesh::bounds() const {
  Eigen::AlignedBox3d b;
  for (const auto& v : vertices) b.extend(v);
  return b;
}

void TriangleMesh::append(const TriangleMesh& other) {
  const int off = static_cast<int>(vertices.size());
  vertices.insert(vertices.end(), other.vertices.begin(), other.vertices.end());
  for (const auto& t : other.triangles) triangles.push_back({t[0] + off, t[1] + off, t[2] + off});
}

void TriangleMesh::transform(const Eigen::Isometry3d& T) {
  for (auto& v : vertices) v = T * v;
  if (T.linear().determinant() < 0) flip();
}

void TriangleMesh::scale(const Eigen::Vector3d& s) {
  for (auto& v : vertices) v = v.cwiseProduct(s);
  if (s.prod() < 0) flip();
}

double TriangleMesh::signed_volume() const {
  double v = 0;
  for (const auto& t : triangles)
    v += vertices[t[0]].dot(vertices[t[1]].cross(vertices[t[2]]));
  return v / 6.0;
}

void TriangleMesh::flip() {
  for (auto& t : triangles) std::swap(t[1], t[2]);
}

std::string MeshDefects::describe() const {
  std::ostringstream os;
  os << triangles << " triangles, " << components << (components == 1 ? " shell" : " shells");
  if (watertight() && degenerate_triangles == 0 && inconsistent_edges == 0) {
    os << ", watertight";
    return os.str();
  }
  if (triangles == 0) os << ", no faces";
  if (open_edges) os << ", " << open_edges << " open edges";
  if (non_manifold_edges) os << ", " << non_manifold_edges << " non-manifold edges";
  if (inconsistent_edges) os << ", " << inconsistent_edges << " inconsistently oriented edges";
  if (degenerate_triangles) os << ", " << degenerate_triangles << " degenerate triangles";
  if (watertight()) os << " (closed)";
  return os.str();
}

std::size_t weld_vertices(TriangleMesh& mesh) {
  std::map<std::tuple<double, double, double>, int> index;
  std::vector<int> remap(mesh.vertices.size());
  std::vector<Eigen::Vector3d> kept;
  std::size_t merged = 0;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const auto& v = mesh.vertices[i];
    auto [it, inserted] = index.try_emplace({v.x(), v.y(), v.z()}, static_cast<int>(kept.size()));
    if (inserted) kept.push_back(v);
    else ++merged;
    remap[i] = it->second;
  }
  for (auto& t : mesh.triangles)
    for (int& k : t) k = remap[k];
  mesh.vertices = std::move(kept);
  return merged;
}

MeshDefects analyse_mesh(const TriangleMesh& input) {
  TriangleMesh mesh = input;
  MeshDefects d;
  d.duplicate_vertices = weld_vertices(mesh);
  d.vertices = mesh.vertices.size();
  d.triangles = mesh.triangles.size();
  const double diag = mesh.empty() ? 0.0 : mesh.bounds().diagonal().norm();
  const double min_area = (1e-12 * diag) * (1e-12 * diag);
  // Edge -> (uses, signed traversal count).
  struct EdgeUse {
    int count = 0;
    int forward = 0;
  };
  std::unordered_map<std::uint64_t, EdgeUse> edges;
  edges.reserve(mesh.triangles.size() * 2);
  auto key = [](int a, int b) {
    return (static_cast<std::uint64_t>(std::min(a, b)) << 32) | static_cast<std::uint32_t>(std::max(a, b));
  };
  // Union-find over triangles for the shell count.
  std::vector<int> parent(mesh.triangles.size());
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  std::unordered_map<std::uint64_t, int> edge_triangle;
  for (std::size_t ti = 0; ti < mesh.triangles.size(); ++ti) {
    const auto& t = mesh.triangles[ti];
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) {
      ++d.degenerate_triangles;
      continue;
    }
    const Eigen::Vector3d n =
        (mesh.vertices[t[1]] - mesh.vertices[t[0]]).cross(mesh.vertices[t[2]] - mesh.vertices[t[0]]);
    if (0.5 * n.norm() <= min_area) ++d.degenerate_triangles;
    for (int e = 0; e < 3; ++e) {
      const int a = t[e], b = t[(e + 1) % 3];
      const auto k = key(a, b);
      EdgeUse& u = edges[k];
      ++u.count;
      u.forward += a < b ? 1 : -1;
      auto [it, inserted] = edge_triangle.try_emplace(k, static_cast<int>(ti));
      if (!inserted) parent[find(static_cast<int>(ti))] = find(it->second);
    }
  }
  for (const auto& [k, u] : edges) {
    if (u.count == 1) ++d.open_edges;
    else if (u.count > 2) ++d.non_manifold_edges;
    else if (u.forward != 0) ++d.inconsistent_edges;
  }
  for (std::size_t ti = 0; ti < mesh.triangles.size(); ++ti) {
    const auto& t = mesh.triangles[ti];
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) continue;
    if (find(static_cast<int>(ti)) == static_cast<int>(ti)) ++d.components;
  }
  return d;
}

TriangleMesh box_mesh(const Eigen::Vector3d& size) {
  TriangleMesh m;
  const Eigen::Vector3d h = 0.5 * size;
  for (int i = 0; i < 8; ++i)
    m.vertices.emplace_back((i & 1) ? h.x() : -h.x(), (i & 2) ? h.y() : -h.y(), (i & 4) ? h.z() : -h.z());
  // Faces (outward, counter-clockwise): -x, +x, -y, +y, -z, +z.
  const int quads[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};
  for (const auto& q : quads) {
    m.triangles.push_back({q[0], q[1], q[2]});
    m.triangles.push_back({q[0], q[2], q[3]});
  }
  return m;
}

}  // namespace decant::kernels
