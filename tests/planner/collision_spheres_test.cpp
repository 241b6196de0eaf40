// Sphere fitting covers the geometry; self-collision pairs exclude what touches by construction.
#include "planner/collision_spheres.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "planner/container_shapes.h"
#include "planner/robot_model.h"

using namespace decant;
using namespace decant::planner;

namespace {

// Random points on the triangles (area-uniform), independent of the fitter's grid.
std::vector<Eigen::Vector3d> random_surface_points(const kernels::TriangleMesh& m, int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<double> cum;
  double total = 0;
  for (const auto& t : m.triangles) {
    total += 0.5 * (m.vertices[t[1]] - m.vertices[t[0]]).cross(m.vertices[t[2]] - m.vertices[t[0]]).norm();
    cum.push_back(total);
  }
  std::uniform_real_distribution<double> U(0, 1);
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < n; ++i) {
    const auto k = std::lower_bound(cum.begin(), cum.end(), U(rng) * total) - cum.begin();
    const auto& t = m.triangles[std::min<std::size_t>(k, m.triangles.size() - 1)];
    double u = U(rng), v = U(rng);
    if (u + v > 1) u = 1 - u, v = 1 - v;
    out.push_back(m.vertices[t[0]] + u * (m.vertices[t[1]] - m.vertices[t[0]]) +
                  v * (m.vertices[t[2]] - m.vertices[t[0]]));
  }
  return out;
}

// Largest (distance to the nearest sphere surface) over the points: <= 0 means covered.
double worst_cover(const std::vector<Eigen::Vector3d>& pts, const std::vector<CollisionSphere>& s) {
  double worst = -1e9;
  for (const auto& p : pts) {
    double best = 1e9;
    for (const auto& c : s) best = std::min(best, (p - c.centre).norm() - c.radius);
    worst = std::max(worst, best);
  }
  return worst;
}

}  // namespace

// Every sampled surface point inside a sphere (exactly: tolerance 0, the fitter adds its
// sampling spacing to each radius, so any point of a triangle is covered). The analytic
// cylinder surface is up to r·(1 − cos(π/32)) = 0.35 mm outside its 32-gon: covered by
// the same 5 mm margin.
TEST(CollisionSpheres, FittedSpheresCoverPrimitivesAndContainers) {
  CollisionShape box;
  box.kind = CollisionShape::Kind::Box;
  box.size = {0.1, 0.2, 0.5};
  box.origin.translation() = Eigen::Vector3d(0.1, 0, 0.2);
  CollisionShape cyl;
  cyl.kind = CollisionShape::Kind::Cylinder;
  cyl.size = {0.07, 0.3, 0};
  cyl.origin.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitX()).toRotationMatrix();
  for (const CollisionShape& c : {box, cyl}) {
    const auto mesh = shape_mesh(c, nullptr);
    const auto spheres = fit_spheres(mesh, 0, 8);
    EXPECT_LE(spheres.size(), 8u);
    EXPECT_LE(worst_cover(random_surface_points(mesh, 20000, 1), spheres), 0.0);
  }
  // The analytic cylinder surface (side and caps), not its tessellation.
  const auto spheres = fit_spheres(shape_mesh(cyl, nullptr), 0, 8);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(0, 1);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 5000; ++i) {
    const double a = 2 * M_PI * U(rng), z = (U(rng) - 0.5) * 0.3, r = i % 3 ? 0.07 : 0.07 * std::sqrt(U(rng));
    const double zz = i % 3 ? z : (i % 2 ? 0.15 : -0.15);
    pts.push_back(cyl.origin * Eigen::Vector3d(r * std::cos(a), r * std::sin(a), zz));
  }
  EXPECT_LE(worst_cover(pts, spheres), 0.0);
  for (const auto& name : shape_names()) {
    const auto mesh = make_container(default_shape(name));
    const auto s = container_spheres(mesh, Eigen::Isometry3d::Identity(), 3, 8);
    EXPECT_LE(s.size(), 8u) << name;
    EXPECT_TRUE(s.front().container);
    EXPECT_LE(worst_cover(random_surface_points(mesh, 20000, 2), s), 0.0) << name;
  }
}

// A 4-link chain with a container on the tip: same-link, adjacent-link and container-tip
// pairs are excluded; links two joints apart that can separate are kept.
TEST(CollisionSpheres, SelfPairsExcludeTouchingByConstruction) {
  RobotModel m;
  m.name = "chain";
  for (const char* n : {"l0", "l1", "l2", "l3"}) m.links.push_back({n, -1, {}});
  for (int k = 0; k < 3; ++k) {
    Joint j;
    j.name = std::string(1, static_cast<char>('a' + k));  // (GCC 12 -Wrestrict misfires on "j" + to_string)
    j.type = JointType::Revolute;
    j.parent_link = k;
    j.child_link = k + 1;
    j.origin.translation() = Eigen::Vector3d(0.3, 0, 0);
    j.axis = Eigen::Vector3d::UnitZ();
    j.lower = -2.5;
    j.upper = 2.5;
    m.links[k + 1].parent_joint = k;
    m.joints.push_back(j);
  }
  m.set_tip("l3");
  SphereSet set;
  for (int l = 0; l < 4; ++l) {
    set.spheres.push_back({l, Eigen::Vector3d(0.0, 0, 0), 0.05, false});
    set.spheres.push_back({l, Eigen::Vector3d(0.15, 0, 0), 0.05, false});
  }
  set.spheres.push_back({3, Eigen::Vector3d(0.3, 0, 0), 0.05, true});
  build_self_collision_pairs(m, set);
  auto has = [&](int a, int b) {
    return std::find(set.self_pairs.begin(), set.self_pairs.end(), std::make_pair(a, b)) != set.self_pairs.end();
  };
  EXPECT_FALSE(has(0, 1));  // same link
  EXPECT_FALSE(has(0, 2));  // adjacent links 0-1
  EXPECT_FALSE(has(7, 8));  // container vs tip link
  EXPECT_TRUE(has(0, 4));   // links 0 and 2
  EXPECT_TRUE(has(0, 6));   // links 0 and 3
  EXPECT_TRUE(has(2, 8));   // link 1 vs the container
  for (const auto& [a, b] : set.self_pairs) EXPECT_LT(a, b);
}
