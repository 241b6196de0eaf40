// Triangle-mesh defect analysis and mesh -> level set, against analytic boxes.
#include "kernels/mesh_level_set.h"

#include <gtest/gtest.h>

#include <cmath>

#include "kernels/error.h"
#include "kernels/triangle_mesh.h"

using namespace decant;
using kernels::TriangleMesh;

namespace {

double box_sdf(const Eigen::Vector3d& x, const Eigen::Vector3d& half) {
  const Eigen::Vector3d q = x.cwiseAbs() - half;
  return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
}

// The box without its +z face (two triangles): 4 open edges.
TriangleMesh open_box(const Eigen::Vector3d& size) {
  TriangleMesh m = kernels::box_mesh(size);
  m.triangles.resize(10);  // faces are -x, +x, -y, +y, -z, +z in pairs
  return m;
}

}  // namespace

TEST(TriangleMesh, BoxIsWatertightWithItsVolume) {
  const TriangleMesh m = kernels::box_mesh({0.2, 0.3, 0.4});
  const auto d = kernels::analyse_mesh(m);
  EXPECT_TRUE(d.watertight()) << d.describe();
  EXPECT_EQ(d.components, 1u);
  EXPECT_EQ(d.inconsistent_edges, 0u);
  EXPECT_NEAR(m.signed_volume(), 0.2 * 0.3 * 0.4, 1e-15);  // exact up to rounding
}

TEST(TriangleMesh, DefectsAreCounted) {
  auto d = kernels::analyse_mesh(open_box({1, 1, 1}));
  EXPECT_EQ(d.open_edges, 4u);
  EXPECT_FALSE(d.watertight());
  EXPECT_NE(d.describe().find("4 open edges"), std::string::npos) << d.describe();

  TriangleMesh fin = kernels::box_mesh({1, 1, 1});
  fin.vertices.emplace_back(2, 0, 0);  // a third triangle on the edge (0,4): non-manifold
  fin.triangles.push_back({0, 4, 8});
  fin.triangles.push_back({1, 1, 2});  // degenerate
  d = kernels::analyse_mesh(fin);
  EXPECT_EQ(d.non_manifold_edges, 1u);
  EXPECT_EQ(d.degenerate_triangles, 1u);

  TriangleMesh two = kernels::box_mesh({1, 1, 1});
  TriangleMesh other = kernels::box_mesh({1, 1, 1});
  other.transform(Eigen::Isometry3d(Eigen::Translation3d(3, 0, 0)));
  two.append(other);
  // Duplicate the vertices of one triangle: welding must merge them back.
  two.vertices.push_back(two.vertices[0]);
  two.triangles[0][0] = static_cast<int>(two.vertices.size()) - 1;
  d = kernels::analyse_mesh(two);
  EXPECT_EQ(d.components, 2u);
  EXPECT_EQ(d.duplicate_vertices, 1u);
  EXPECT_TRUE(d.watertight());
}

// A watertight box: signed level set. meshToLevelSet computes exact distances to the
// triangles at voxel centres within the band, stored as float: 1e-6 m (float epsilon
// times ~1 m of coordinates, with margin).
TEST(MeshLevelSet, WatertightBoxIsSignedAndExact) {
  const Eigen::Vector3d size(0.1, 0.06, 0.04), half = 0.5 * size;
  kernels::MeshLevelSetOptions opt;
  opt.voxel_size = 0.002;
  const auto ls = kernels::mesh_to_level_set(kernels::box_mesh(size), opt);
  EXPECT_FALSE(ls.shell);
  EXPECT_NE(ls.report.find("signed"), std::string::npos) << ls.report;
  auto acc = ls.grid->getConstAccessor();
  int checked = 0;
  for (auto it = ls.grid->cbeginValueOn(); it; ++it) {
    const openvdb::Vec3d w = ls.grid->indexToWorld(it.getCoord());
    const double want = box_sdf({w.x(), w.y(), w.z()}, half);
    if (std::abs(want) < 2.5 * opt.voxel_size) {
      EXPECT_NEAR(*it, want, 1e-6) << w;
      ++checked;
    }
  }
  EXPECT_GT(checked, 1000);
  EXPECT_LT(acc.getValue(openvdb::Coord(0, 0, 0)), 0.0f);    // deep inside: negative
  EXPECT_GT(acc.getValue(openvdb::Coord(100, 0, 0)), 0.0f);  // far outside: positive
}

// An open box: not watertight, so a shell φ = |d| − h (h = one voxel by default).
TEST(MeshLevelSet, OpenMeshBecomesShellOrIsRefused) {
  kernels::MeshLevelSetOptions opt;
  opt.voxel_size = 0.002;
  const auto ls = kernels::mesh_to_level_set(open_box({0.1, 0.1, 0.1}), opt);
  EXPECT_TRUE(ls.shell);
  EXPECT_DOUBLE_EQ(ls.shell_half_thickness, 0.002);
  EXPECT_NE(ls.report.find("4 open edges"), std::string::npos) << ls.report;
  auto acc = ls.grid->getConstAccessor();
  // Centre of the box is 0.05 m from every wall: outside the shell (positive).
  EXPECT_GT(acc.getValue(openvdb::Coord(0, 0, 0)), 0.0f);
  // On the -x wall (x = -0.05 = voxel -25): inside the shell, φ = −h (float: 1e-6).
  EXPECT_NEAR(acc.getValue(openvdb::Coord(-25, 0, 0)), -0.002, 1e-6);
  // Two voxels outside the wall: 0.004 − 0.002.
  EXPECT_NEAR(acc.getValue(openvdb::Coord(-27, 0, 0)), 0.002, 1e-6);
  opt.refuse_defects = true;
  try {
    kernels::mesh_to_level_set(open_box({0.1, 0.1, 0.1}), opt);
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("open edges"), std::string::npos) << e.what();
  }
  EXPECT_THROW(kernels::mesh_to_level_set(TriangleMesh{}, opt), Error);
}

// Unsigned distance of a box at voxel centres within the band: exact to float (1e-6).
TEST(MeshLevelSet, UnsignedDistanceOfABox) {
  const Eigen::Vector3d size(0.2, 0.2, 0.1), half = 0.5 * size;
  const auto grid = kernels::mesh_to_unsigned_distance(kernels::box_mesh(size), 0.01, 0.05);
  int checked = 0;
  for (auto it = grid->cbeginValueOn(); it; ++it) {
    const openvdb::Vec3d w = grid->indexToWorld(it.getCoord());
    const double want = std::abs(box_sdf({w.x(), w.y(), w.z()}, half));
    if (want < 0.04) {
      EXPECT_NEAR(*it, want, 1e-6) << w;
      ++checked;
    }
  }
  EXPECT_GT(checked, 500);
}
