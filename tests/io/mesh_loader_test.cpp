// OBJ/STL loading with defect reports, and the opening analysis on the real containers.
#include "io/mesh_loader.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "kernels/error.h"
#include "planner/container_analysis.h"
#include "tests/temp_dir.h"

namespace fs = std::filesystem;
using namespace decant;

namespace {
const fs::path kData = fs::path(DECANT_TEST_DATA_DIR);
// This process's scratch directory, removed at exit (each test runs in its own process).
const fs::path& scratch() {
  static const decant::test::TempDir dir("mesh_loader");
  return dir.path();
}

void write_binary_stl(const fs::path& f, const kernels::TriangleMesh& m) {
  std::ofstream os(f, std::ios::binary);
  char header[80] = "solid but actually binary";
  os.write(header, 80);
  const std::uint32_t n = static_cast<std::uint32_t>(m.triangles.size());
  os.write(reinterpret_cast<const char*>(&n), 4);
  for (const auto& t : m.triangles) {
    float buf[12] = {0, 0, 0};
    for (int k = 0; k < 3; ++k)
      for (int c = 0; c < 3; ++c) buf[3 + 3 * k + c] = static_cast<float>(m.vertices[t[k]][c]);
    os.write(reinterpret_cast<const char*>(buf), 48);
    const std::uint16_t attr = 0;
    os.write(reinterpret_cast<const char*>(&attr), 2);
  }
}

void write_ascii_stl(const fs::path& f, const kernels::TriangleMesh& m) {
  std::ofstream os(f);
  os << "solid box\n";
  for (const auto& t : m.triangles) {
    os << " facet normal 0 0 0\n  outer loop\n";
    for (int k = 0; k < 3; ++k)
      os << "   vertex " << m.vertices[t[k]].x() << " " << m.vertices[t[k]].y() << " "
         << m.vertices[t[k]].z() << "\n";
    os << "  endloop\n endfacet\n";
  }
  os << "endsolid box\n";
}
}  // namespace

TEST(MeshLoader, ObjRoundTripAndStlBothFlavours) {
  const auto box = kernels::box_mesh({0.25, 0.5, 1.0});  // binary fractions: exact in float
  io::write_obj(scratch() / "box.obj", box, "a box\ntwo lines");
  write_binary_stl(scratch() / "box_bin.stl", box);
  write_ascii_stl(scratch() / "box_ascii.STL", box);
  for (const char* f : {"box.obj", "box_bin.stl", "box_ascii.STL"}) {
    const auto m = io::load_mesh(scratch() / f);
    EXPECT_EQ(m.mesh.triangles.size(), 12u) << f;
    EXPECT_EQ(m.mesh.vertices.size(), 8u) << f;  // STL welded back to 8 vertices
    EXPECT_TRUE(m.defects.watertight()) << f << ": " << m.defects.describe();
    EXPECT_NEAR(m.mesh.signed_volume(), 0.125, 1e-12) << f;
  }
  const auto scaled = io::load_mesh(scratch() / "box.obj", Eigen::Vector3d(2, 2, 2));
  EXPECT_NEAR(scaled.mesh.signed_volume(), 1.0, 1e-12);
}

TEST(MeshLoader, BadFilesNameTheFileAndTheProblem) {
  std::ofstream(scratch() / "empty.obj") << "# nothing\nv 0 0 0\n";
  std::ofstream(scratch() / "junk.stl") << "not a mesh";
  std::ofstream(scratch() / "mesh.ply") << "ply";
  auto expect = [](const fs::path& f, const char* what) {
    try {
      io::load_mesh(f);
      FAIL() << f << ": no throw";
    } catch (const Error& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(f.filename().string()), std::string::npos) << msg;
      EXPECT_NE(msg.find(what), std::string::npos) << msg;
    }
  };
  expect(scratch() / "missing.obj", "not found");
  expect(scratch() / "empty.obj", "no faces");
  expect(scratch() / "junk.stl", "not an STL");
  expect(scratch() / "mesh.ply", "unknown mesh format");
}

// Defects of the real meshes as documented in ../shared/data/README.md.
TEST(MeshLoader, RealMeshDefectsAreReported) {
  const auto mug = io::load_mesh(kData / "containers/bullet3/mug.obj");
  EXPECT_EQ(mug.defects.open_edges, 24u) << mug.defects.describe();
  const auto bottle = io::load_mesh(kData / "containers/pyrobolearn/bottle1.obj");
  EXPECT_TRUE(bottle.defects.watertight()) << bottle.defects.describe();
  EXPECT_EQ(bottle.mesh.triangles.size(), 810u);
  const auto link6 = io::load_mesh(kData / "robots/franka_panda-bullet3/meshes/collision/link6.obj");
  EXPECT_GT(link6.defects.open_edges, 0u) << link6.defects.describe();  // "link6 is open"
  const auto kuka = io::load_mesh(kData / "robots/kuka_iiwa-bullet3/meshes/link_1.stl");
  EXPECT_GT(kuka.mesh.triangles.size(), 1000u);
}

// The real containers: the opening centre lies on the rim plane (the top of the mesh,
// within 1.5 voxels: the rim plane is placed to half a voxel and real rims are not quite
// flat) and inside the rim (its horizontal distance from the rim vertices' centroid is
// less than the smallest rim radius).
TEST(ContainerAnalysisReal, OpeningCentreOnTheRimPlaneInsideTheRim) {
  std::vector<fs::path> files = {
      kData / "containers/pyrobolearn/bottle1.obj", kData / "containers/pyrobolearn/bottle2.obj",
      kData / "containers/pyrobolearn/bottle3.obj", kData / "containers/pyrobolearn/ikea_glass.obj",
      kData / "containers/bullet3/mug.obj"};
  // The YCB scans are over 1 MB and not bundled: used when ../shared/data is present.
  const fs::path ycb = fs::path(DECANT_SOURCE_DIR) / "../shared/data/containers/ycb";
  for (const char* m : {"mug", "blue_cup", "bowl"})
    if (fs::exists(ycb / m / "textured.obj")) files.push_back(ycb / m / "textured.obj");
  for (const fs::path& f : files) {
    const auto loaded = io::load_mesh(f);
    planner::ContainerAnalysisOptions opt;
    opt.name = f.string();
    const auto g = planner::analyse_container(loaded.mesh, opt);
    const double top = g.bounds.max().z();
    std::vector<Eigen::Vector3d> rim;
    for (const auto& v : loaded.mesh.vertices)
      if (v.z() > top - 2 * g.voxel_size) rim.push_back(v);
    Eigen::Vector2d c = Eigen::Vector2d::Zero();
    for (const auto& v : rim) c += v.head<2>();
    c /= static_cast<double>(rim.size());
    double rmin = 1e9;
    for (const auto& v : rim) rmin = std::min(rmin, (v.head<2>() - c).norm());
    const double off = (g.opening_centre.head<2>() - c).norm();
    std::cout << f.filename() << ": " << g.report << "\n  c_O = " << g.opening_centre.transpose()
              << ", rim top " << top << ", |c_O.z - top| = " << std::abs(g.opening_centre.z() - top) * 1e3
              << " mm, horizontal offset " << off * 1e3 << " mm (rim radius >= " << rmin * 1e3
              << " mm), cavity " << g.cavity_volume * 1e6 << " ml\n";
    EXPECT_NEAR(g.opening_centre.z(), top, 1.5 * g.voxel_size) << f;
    EXPECT_LT(off, rmin) << f;
  }
}
