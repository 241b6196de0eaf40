// Mesh -> level set (see mesh_level_set.h). The only file that instantiates OpenVDB's
// mesh-to-volume templates.
#include "kernels/mesh_level_set.h"

#include <openvdb/tools/ChangeBackground.h>
#include <openvdb/tools/LevelSetUtil.h>
#include <openvdb/tools/MeshToVolume.h>

#include <cmath>
#include <sstream>

#include "kernels/error.h"

namespace decant::kernels {

namespace {

struct VdbMesh {
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> triangles;
};

// OpenVDB's mesh-to-volume takes world-space points and converts them with `xform`.
VdbMesh to_vdb(const TriangleMesh& mesh) {
  VdbMesh m;
  m.points.reserve(mesh.vertices.size());
  for (const auto& v : mesh.vertices)
    m.points.emplace_back(static_cast<float>(v.x()), static_cast<float>(v.y()), static_cast<float>(v.z()));
  m.triangles.reserve(mesh.triangles.size());
  for (const auto& t : mesh.triangles)
    if (t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
      m.triangles.emplace_back(t[0], t[1], t[2]);
  return m;
}

void check_voxel(double voxel) {
  if (!(voxel > 0) || !std::isfinite(voxel))
    fail("mesh level set: voxel size ", voxel, " m; expected a positive number");
}

}  // namespace

MeshLevelSet mesh_to_level_set(const TriangleMesh& mesh, const MeshLevelSetOptions& opt) {
  openvdb::initialize();
  check_voxel(opt.voxel_size);
  if (mesh.empty()) fail("mesh level set: the mesh has no triangles");
  MeshLevelSet out;
  out.defects = analyse_mesh(mesh);
  auto xform = openvdb::math::Transform::createLinearTransform(opt.voxel_size);
  TriangleMesh welded = mesh;
  weld_vertices(welded);
  const VdbMesh im = to_vdb(welded);
  const std::vector<openvdb::Vec4I> no_quads;
  std::ostringstream report;
  report << out.defects.describe() << "; ";
  if (out.defects.watertight()) {
    out.grid = openvdb::tools::meshToSignedDistanceField<openvdb::FloatGrid>(
        *xform, im.points, im.triangles, no_quads, static_cast<float>(opt.exterior_width),
        static_cast<float>(opt.interior_width));
    report << "signed level set (meshToLevelSet)";
  } else {
    if (opt.refuse_defects)
      fail("mesh level set: the mesh is not watertight (", out.defects.describe(),
           "); expected a closed surface (or allow repair as a thin shell)");
    const double h = opt.shell_half_thickness > 0 ? opt.shell_half_thickness : opt.voxel_size;
    const double band = opt.exterior_width * opt.voxel_size + h;
    out.grid = openvdb::tools::meshToUnsignedDistanceField<openvdb::FloatGrid>(
        *xform, im.points, im.triangles, no_quads, static_cast<float>(band / opt.voxel_size));
    const float hf = static_cast<float>(h);
    for (auto it = out.grid->tree().beginValueOn(); it; ++it) it.setValue(*it - hf);
    const float bg = out.grid->background() - hf;
    openvdb::tools::changeBackground(out.grid->tree(), bg);
    out.grid->setGridClass(openvdb::GRID_LEVEL_SET);
    out.shell = true;
    out.shell_half_thickness = h;
    report << "not watertight, so treated as a thin wall: unsigned distance - " << h * 1e3
           << " mm (a shell " << 2 * h * 1e3 << " mm thick around every triangle)";
  }
  out.grid->setTransform(xform);
  out.grid->setName("solid");
  out.report = report.str();
  return out;
}

openvdb::FloatGrid::Ptr mesh_to_unsigned_distance(const TriangleMesh& mesh, double voxel_size,
                                                  double band) {
  openvdb::initialize();
  check_voxel(voxel_size);
  if (mesh.empty()) fail("distance field: the obstacle mesh has no triangles");
  if (!(band > 0)) fail("distance field: band ", band, " m; expected a positive width");
  auto xform = openvdb::math::Transform::createLinearTransform(voxel_size);
  const VdbMesh im = to_vdb(mesh);
  const std::vector<openvdb::Vec4I> no_quads;
  auto grid = openvdb::tools::meshToUnsignedDistanceField<openvdb::FloatGrid>(
      *xform, im.points, im.triangles, no_quads, static_cast<float>(band / voxel_size));
  grid->setTransform(xform);
  grid->setName("distance");
  return grid;
}

}  // namespace decant::kernels
