// Collision spheres: fitting and self-collision pairs (see collision_spheres.h).
#include "planner/collision_spheres.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>
#include <sstream>

#include "kernels/error.h"
#include "planner/robot_model.h"

namespace decant::planner {

namespace {

// Grid samples on every triangle: any surface point is within `spacing` of one.
std::vector<Eigen::Vector3d> sample_surface(const kernels::TriangleMesh& m, double spacing) {
  std::vector<Eigen::Vector3d> out;
  for (const auto& t : m.triangles) {
    const Eigen::Vector3d a = m.vertices[t[0]], b = m.vertices[t[1]], c = m.vertices[t[2]];
    const double e = std::max({(b - a).norm(), (c - b).norm(), (a - c).norm()});
    const int n = std::max(1, static_cast<int>(std::ceil(e / spacing)));
    for (int i = 0; i <= n; ++i)
      for (int j = 0; j <= n - i; ++j) {
        const double u = static_cast<double>(i) / n, v = static_cast<double>(j) / n;
        out.push_back(a + u * (b - a) + v * (c - a));
      }
  }
  return out;
}

bool spheres_overlap(const std::vector<int>& A, const std::vector<int>& B,
                     const std::vector<Eigen::Vector3d>& x, const std::vector<CollisionSphere>& s) {
  for (int i : A)
    for (int j : B)
      if ((x[i] - x[j]).norm() < s[i].radius + s[j].radius) return true;
  return false;
}

}  // namespace

std::vector<CollisionSphere> fit_spheres(const kernels::TriangleMesh& surface, int link,
                                         int max_count, double spacing) {
  if (surface.empty()) fail("fit_spheres: the surface has no triangles");
  if (max_count < 1) fail("fit_spheres: max_count ", max_count, "; expected >= 1");
  if (!(spacing > 0)) fail("fit_spheres: spacing ", spacing, "; expected > 0");
  const std::vector<Eigen::Vector3d> pts = sample_surface(surface, spacing);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : pts) mean += p;
  mean /= static_cast<double>(pts.size());
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (const auto& p : pts) C += (p - mean) * (p - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
  const Eigen::Vector3d axis = es.eigenvectors().col(2);  // largest spread
  double lo = 1e300, hi = -1e300, cross = 0;
  for (const auto& p : pts) {
    const double t = (p - mean).dot(axis);
    lo = std::min(lo, t);
    hi = std::max(hi, t);
    cross = std::max(cross, ((p - mean) - t * axis).norm());
  }
  const double length = hi - lo;
  // About one slab per cross-section diameter, bounded.
  int k = static_cast<int>(std::ceil(length / std::max(2 * cross, 1e-9) * 1.5));
  k = std::clamp(k, 1, max_count);
  std::vector<Eigen::AlignedBox3d> box(k);
  std::vector<std::vector<const Eigen::Vector3d*>> slab(k);
  for (const auto& p : pts) {
    const double t = (p - mean).dot(axis);
    const int i = std::min(k - 1, static_cast<int>((t - lo) / std::max(length, 1e-12) * k));
    box[i].extend(p);
    slab[i].push_back(&p);
  }
  std::vector<CollisionSphere> out;
  for (int i = 0; i < k; ++i) {
    if (slab[i].empty()) continue;
    CollisionSphere s;
    s.link = link;
    s.centre = box[i].center();
    double r = 0;
    for (const Eigen::Vector3d* p : slab[i]) r = std::max(r, (*p - s.centre).norm());
    s.radius = r + spacing;
    out.push_back(s);
  }
  return out;
}

kernels::TriangleMesh shape_mesh(const CollisionShape& shape, const MeshProvider& meshes) {
  kernels::TriangleMesh m;
  switch (shape.kind) {
    case CollisionShape::Kind::Box:
      m = kernels::box_mesh(shape.size);
      break;
    case CollisionShape::Kind::Cylinder: {
      const double r = shape.size.x(), h = shape.size.y();
      const int n = 32;
      for (int z = 0; z < 2; ++z)
        for (int j = 0; j < n; ++j)
          m.vertices.emplace_back(r * std::cos(2 * M_PI * j / n), r * std::sin(2 * M_PI * j / n), (z - 0.5) * h);
      m.vertices.emplace_back(0, 0, -0.5 * h);
      m.vertices.emplace_back(0, 0, 0.5 * h);
      for (int j = 0; j < n; ++j) {
        const int j1 = (j + 1) % n;
        m.triangles.push_back({j, j1, n + j1});
        m.triangles.push_back({j, n + j1, n + j});
        m.triangles.push_back({2 * n, j1, j});
        m.triangles.push_back({2 * n + 1, n + j, n + j1});
      }
      break;
    }
    case CollisionShape::Kind::Sphere: {
      const double r = shape.size.x();
      const int nt = 12, np = 24;
      m.vertices.emplace_back(0, 0, -r);
      for (int i = 1; i < nt; ++i)
        for (int j = 0; j < np; ++j) {
          const double th = M_PI * i / nt - 0.5 * M_PI, ph = 2 * M_PI * j / np;
          m.vertices.emplace_back(r * std::cos(th) * std::cos(ph), r * std::cos(th) * std::sin(ph), r * std::sin(th));
        }
      m.vertices.emplace_back(0, 0, r);
      const int top = static_cast<int>(m.vertices.size()) - 1;
      for (int j = 0; j < np; ++j) {
        const int j1 = (j + 1) % np;
        m.triangles.push_back({0, 1 + j1, 1 + j});
        for (int i = 0; i + 1 < nt - 1; ++i) {
          const int a = 1 + i * np;
          m.triangles.push_back({a + j, a + j1, a + np + j1});
          m.triangles.push_back({a + j, a + np + j1, a + np + j});
        }
        const int a = 1 + (nt - 2) * np;
        m.triangles.push_back({top, a + j, a + j1});
      }
      break;
    }
    case CollisionShape::Kind::Mesh:
      if (!meshes) fail("collision mesh '", shape.mesh_path, "': no mesh provider given");
      m = meshes(shape.mesh_path, shape.size);
      break;
  }
  m.transform(shape.origin);
  return m;
}

SphereSet robot_spheres(const RobotModel& model, int max_per_link, const MeshProvider& meshes,
                        std::vector<std::string>* report) {
  SphereSet set;
  for (int l = 0; l < static_cast<int>(model.links.size()); ++l) {
    const auto& link = model.links[l];
    if (link.collision.empty()) continue;
    int given = 0;
    kernels::TriangleMesh other;
    std::ostringstream what;
    for (const auto& c : link.collision) {
      if (c.kind == CollisionShape::Kind::Sphere) {
        set.spheres.push_back({l, c.origin.translation(), c.size.x(), false});
        ++given;
      } else {
        other.append(shape_mesh(c, meshes));
      }
    }
    int fitted = 0;
    if (!other.empty()) {
      const int budget = std::max(1, max_per_link - given);
      for (auto& s : fit_spheres(other, l, budget)) {
        set.spheres.push_back(s);
        ++fitted;
      }
    }
    if (report) {
      what << link.name << ": " << given << " URDF spheres";
      if (!other.empty()) what << ", " << fitted << " fitted to " << other.triangles.size() << " triangles";
      report->push_back(what.str());
    }
  }
  return set;
}

std::vector<CollisionSphere> container_spheres(const kernels::TriangleMesh& surface,
                                               const Eigen::Isometry3d& tip_T_container,
                                               int tip_link, int max_count) {
  auto out = fit_spheres(surface, tip_link, max_count);
  for (auto& s : out) {
    s.centre = tip_T_container * s.centre;
    s.container = true;
  }
  return out;
}

void build_self_collision_pairs(const RobotModel& model, SphereSet& set) {
  const auto& s = set.spheres;
  const int nl = static_cast<int>(model.links.size());
  // Group: link index, or nl for the container.
  auto group = [&](int i) { return s[i].container ? nl : s[i].link; };
  std::vector<std::vector<int>> members(nl + 1);
  for (int i = 0; i < static_cast<int>(s.size()); ++i) members[group(i)].push_back(i);
  auto parent = [&](int l) {
    return model.links[l].parent_joint < 0 ? -1 : model.joints[model.links[l].parent_joint].parent_link;
  };
  std::set<std::pair<int, int>> excluded;
  for (int a = 0; a <= nl; ++a)
    for (int b = a + 1; b <= nl; ++b) {
      if (members[a].empty() || members[b].empty()) continue;
      if (b == nl) {
        if (a == model.tip_link) excluded.insert({a, b});
        continue;
      }
      if (parent(a) == b || parent(b) == a) excluded.insert({a, b});
    }
  // Touch by construction: overlapping in every sampled configuration.
  std::set<std::pair<int, int>> always;
  for (int a = 0; a <= nl; ++a)
    for (int b = a + 1; b <= nl; ++b)
      if (!members[a].empty() && !members[b].empty() && !excluded.count({a, b})) always.insert({a, b});
  if (model.dofs() > 0 && !always.empty()) {
    std::mt19937 rng(12345);
    RobotData data(model);
    std::vector<Eigen::Vector3d> x(s.size());
    const Eigen::VectorXd lo = model.lower_limits(), hi = model.upper_limits();
    for (int trial = 0; trial < 256 && !always.empty(); ++trial) {
      Eigen::VectorXd q(model.dofs());
      for (int d = 0; d < model.dofs(); ++d) {
        const double l = std::isfinite(lo[d]) ? lo[d] : -M_PI, h = std::isfinite(hi[d]) ? hi[d] : M_PI;
        q[d] = std::uniform_real_distribution<double>(l, h)(rng);
      }
      forward_kinematics(model, data, q);
      for (std::size_t i = 0; i < s.size(); ++i) x[i] = data.link_pose[s[i].link] * s[i].centre;
      for (auto it = always.begin(); it != always.end();)
        it = spheres_overlap(members[it->first], members[it->second], x, s) ? std::next(it) : always.erase(it);
    }
    excluded.insert(always.begin(), always.end());
  }
  set.self_pairs.clear();
  for (int i = 0; i < static_cast<int>(s.size()); ++i)
    for (int j = i + 1; j < static_cast<int>(s.size()); ++j) {
      int a = group(i), b = group(j);
      if (a == b) continue;
      if (a > b) std::swap(a, b);
      if (!excluded.count({a, b})) set.self_pairs.push_back({i, j});
    }
}

}  // namespace decant::planner
