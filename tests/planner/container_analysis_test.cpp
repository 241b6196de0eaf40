// Generated containers: the watershed opening and the cavity against the known answers
// of their parametric shapes (opening centre (0, 0, height), +z; cavity volume from the
// revolved profile).
#include "planner/container_analysis.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <iostream>
#include <vector>

#include "kernels/error.h"
#include "planner/container_shapes.h"

using namespace decant;
using namespace decant::planner;

namespace {

struct Case {
  const char* shape;
  double voxel;
};

}  // namespace

TEST(ContainerShapes, AreWatertightWithConsistentOrientation) {
  for (const auto& name : shape_names()) {
    const auto mesh = make_container(default_shape(name));
    const auto d = kernels::analyse_mesh(mesh);
    EXPECT_TRUE(d.watertight()) << name << ": " << d.describe();
    EXPECT_EQ(d.inconsistent_edges, 0u) << name;
    EXPECT_EQ(d.degenerate_triangles, 0u) << name;
    EXPECT_EQ(d.components, name == "cup" ? 2u : (name == "tank" ? 5u : 1u)) << name;  // handle / boxes
    EXPECT_GT(mesh.signed_volume(), 0.0) << name;
    EXPECT_NEAR(mesh.bounds().max().z(), default_shape(name).height, 1e-12) << name;
  }
}

TEST(ContainerShapes, BadParametersNameTheField) {
  auto p = default_shape("bottle");
  p.neck_radius = 0.05;
  try {
    make_container(p);
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("neck_radius"), std::string::npos) << e.what();
  }
  EXPECT_THROW(default_shape("vase"), Error);
}

// The opening centre within one voxel of (0, 0, height) (the tolerance: the
// watershed works in whole voxels; the rim plane is placed to half a voxel). The cavity
// volume within 3 %: the cavity's boundary is sampled on voxel centres with a smoothed
// Heaviside, an error of about (wall area × voxel / 10) — 1–2 % at these sizes.
TEST(ContainerAnalysis, GeneratedOpeningsAndCavities) {
  for (const Case c : {Case{"bottle", 0.0015}, Case{"cup", 0.0015}, Case{"glass", 0.0015},
                       Case{"bowl", 0.002}}) {
    const auto p = default_shape(c.shape);
    ContainerAnalysisOptions opt;
    opt.voxel_size = c.voxel;
    opt.name = c.shape;
    const ContainerGeometry g = analyse_container(make_container(p), opt);
    const Eigen::Vector3d known(0, 0, p.height);
    const double err = (g.opening_centre - known).norm();
    std::cout << c.shape << ": opening centre error " << err * 1e3 << " mm (voxel "
              << c.voxel * 1e3 << " mm), cavity " << g.cavity_volume * 1e6 << " ml vs "
              << container_cavity_volume(p) * 1e6 << " ml, opening area " << g.opening_area * 1e4
              << " cm²\n";
    EXPECT_LT(err, c.voxel) << c.shape;
    EXPECT_LT((g.opening_frame.linear().col(2) - Eigen::Vector3d::UnitZ()).norm(), 1e-12);
    EXPECT_LT((g.opening_frame.translation() - g.opening_centre).norm(), 1e-15);
    EXPECT_NEAR(g.cavity_volume, container_cavity_volume(p), 0.03 * container_cavity_volume(p))
        << c.shape;
    EXPECT_FALSE(g.shell);
    // The cavity level set: negative at the cavity's centre, positive in the wall, above
    // the rim and outside.
    auto acc = g.cavity->getConstAccessor();
    auto at = [&](double x, double y, double z) {
      return acc.getValue(openvdb::Coord::round(g.cavity->worldToIndex(openvdb::Vec3d(x, y, z))));
    };
    EXPECT_LT(at(0, 0, 0.5 * (p.bottom + p.height)), 0.0f) << c.shape;
    EXPECT_GT(at(0, 0, p.height + 0.01), 0.0f) << c.shape;
    EXPECT_GT(at(p.radius + 0.01, 0, 0.5 * p.height), 0.0f) << c.shape;
    EXPECT_GT(at(0, 0, 0.5 * p.bottom), 0.0f) << c.shape;  // in the base
  }
}

// The bottle's opening is its neck: area π r_neck² within 15 % (a disc of 6.7 voxels
// radius has a staircase boundary: ±1/r ≈ 15 % at worst).
TEST(ContainerAnalysis, BottleOpeningIsTheNeck) {
  const auto p = default_shape("bottle");
  ContainerAnalysisOptions opt;
  opt.voxel_size = 0.0015;
  const auto g = analyse_container(make_container(p), opt);
  EXPECT_NEAR(g.opening_area, M_PI * p.neck_radius * p.neck_radius,
              0.15 * M_PI * p.neck_radius * p.neck_radius);
}

// Fill helpers: half the volume below fill_height(0.5), within 2 % (voxel layers); the
// fill region's volume agrees with cavity_volume_below.
TEST(ContainerAnalysis, FillHeightAndRegion) {
  const auto p = default_shape("glass");
  ContainerAnalysisOptions opt;
  opt.voxel_size = 0.002;
  const auto g = analyse_container(make_container(p), opt);
  const double h = fill_height(g, 0.5);
  EXPECT_GT(h, p.bottom);
  EXPECT_LT(h, p.height);
  EXPECT_NEAR(cavity_volume_below(g, h), 0.5 * g.cavity_volume, 0.02 * g.cavity_volume);
  const auto region = fill_region(g, h);
  auto acc = region->getConstAccessor();
  auto at = [&](double z) {
    return acc.getValue(openvdb::Coord::round(region->worldToIndex(openvdb::Vec3d(0, 0, z))));
  };
  EXPECT_LT(at(0.5 * (p.bottom + h)), 0.0f);
  EXPECT_GT(at(h + 0.01), 0.0f);
  EXPECT_THROW(fill_height(g, 1.5), Error);
}

// A closed hollow box has a cavity nothing drains into: no opening, and the error says so.
TEST(ContainerAnalysis, ClosedContainerHasNoOpening) {
  kernels::TriangleMesh outer = kernels::box_mesh({0.1, 0.1, 0.1});
  kernels::TriangleMesh inner = kernels::box_mesh({0.08, 0.08, 0.08});
  inner.flip();
  outer.append(inner);
  ContainerAnalysisOptions opt;
  opt.voxel_size = 0.002;
  opt.name = "closed_box";
  try {
    analyse_container(outer, opt);
    FAIL() << "no throw";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("closed_box"), std::string::npos) << msg;
    EXPECT_NE(msg.find("no opening"), std::string::npos) << msg;
  }
}

// The liquid grid's view of a 2 mm-walled bottle at voxel h = 1 cm: walls grown outward by
// 1.5 h. Checked at points whose answer the geometry fixes (the axis, the body's wall, the
// neck, above the rim) with a margin of one voxel h for the trilinear sampling at h; and as
// the engine sees it: the grid's nodes (Batty's fractions sample the solid there), at
// several offsets of the lattice against the bottle, hold the liquid — a 6-connected flood
// through open nodes from the body's centre never gets out below the neck.
TEST(ContainerAnalysis, SimulationSolidGrowsThinWallsOutwardOnly) {
  const auto p = default_shape("bottle");
  ContainerAnalysisOptions opt;
  opt.voxel_size = 0.0015;
  const auto g = analyse_container(make_container(p), opt);
  const double h = 0.01, grow = 1.5 * h;
  const auto sim = simulation_solid(g, h, grow);
  kernels::LevelSet::Sampler s(*sim);
  const double z_mid = 0.09, r_out = p.radius;
  // The cavity and the bore stay open, up through the rim.
  EXPECT_GT(s.value({0, 0, z_mid}), r_out - p.wall - h);
  for (double z = 0.2; z <= g.rim_height + 0.02; z += 0.005) EXPECT_GT(s.value({0, 0, z}), 0.0) << "bore at z " << z;
  EXPECT_GT(s.value({r_out - p.wall - h, 0, z_mid}), 0.0);
  // The body's wall is solid from its outer face to r_out + grow (less a voxel).
  for (double r = r_out; r <= r_out + grow - h; r += 0.002) EXPECT_LT(s.value({r, 0, z_mid}), 0.0) << "r " << r;
  EXPECT_GT(s.value({r_out + grow + h, 0, z_mid}), 0.0);
  // The neck is grown, but nothing grows above the rim plane.
  const double r_neck_out = p.neck_radius + p.wall;
  EXPECT_LT(s.value({r_neck_out + 0.5 * grow, 0, g.rim_height - 0.03}), 0.0);
  EXPECT_GT(s.value({r_neck_out + 0.5 * grow, 0, g.rim_height + h}), 0.0);
  EXPECT_THROW(simulation_solid(g, 0.0, grow), Error);

  for (const double offset : {0.0, 0.27, 0.5, 0.81}) {
    const double o = offset * h;
    const int n = 16, nz = 34;  // nodes i*h + o for i in [-n/2, n/2), z in [-2h, 32h)
    auto node = [&](int i, int j, int k) { return Eigen::Vector3d((i - n / 2) * h + o, (j - n / 2) * h + o, (k - 2) * h + o); };
    auto open = [&](int i, int j, int k) { return s.value(node(i, j, k)) >= 0; };
    std::vector<char> seen(n * n * nz, 0);
    std::vector<std::array<int, 3>> stack{{n / 2, n / 2, static_cast<int>((z_mid - o) / h) + 2}};
    ASSERT_TRUE(open(stack[0][0], stack[0][1], stack[0][2]));
    bool escaped = false;
    while (!stack.empty() && !escaped) {
      const auto [i, j, k] = stack.back();
      stack.pop_back();
      if (i < 0 || j < 0 || k < 0 || i >= n || j >= n || k >= nz) { escaped = true; break; }
      char& v = seen[(i * n + j) * nz + k];
      if (v || !open(i, j, k) || node(i, j, k).z() > g.rim_height - p.neck_length) continue;  // stop below the neck
      v = 1;
      const Eigen::Vector3d x = node(i, j, k);
      if (std::hypot(x.x(), x.y()) > r_out + 0.5 * h || x.z() < 0) escaped = true;
      for (auto d : {std::array<int, 3>{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}})
        stack.push_back({i + d[0], j + d[1], k + d[2]});
    }
    EXPECT_FALSE(escaped) << "lattice offset " << offset << " h: the liquid gets through the wall";
  }
}
