#include "tools/surface_distance.h"

#include <openvdb/tools/ParticlesToLevelSet.h>
#include <openvdb/tools/VolumeToMesh.h>
#include <openvdb/tools/VolumeToSpheres.h>

#include <cmath>

#include "kernels/error.h"

namespace decant::cli {
namespace {

// ParticlesToLevelSet's particle list (positions only: one radius for all).
struct ParticleList {
  using PosType = openvdb::Vec3R;
  const std::vector<kernels::Vec3f>& p;
  std::size_t size() const { return p.size(); }
  void getPos(std::size_t n, openvdb::Vec3R& xyz) const { xyz = openvdb::Vec3R(p[n].x, p[n].y, p[n].z); }
};

}  // namespace

LiquidSurface liquid_surface(const std::vector<kernels::Vec3f>& positions, double radius, double voxel) {
  DECANT_CHECK(voxel > 0 && radius >= 1.5 * voxel, "liquid_surface: radius ", radius, " m must be at least 1.5 voxels (",
               voxel, " m)");
  openvdb::initialize();
  LiquidSurface s;
  s.grid = openvdb::createLevelSet<openvdb::FloatGrid>(voxel, /*halfWidth=*/3.0);
  if (positions.empty()) return s;
  openvdb::tools::ParticlesToLevelSet<openvdb::FloatGrid> raster(*s.grid);
  raster.rasterizeSpheres(ParticleList{positions}, radius);  // radius in world units
  raster.finalize(/*prune=*/true);
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> triangles;
  std::vector<openvdb::Vec4I> quads;
  openvdb::tools::volumeToMesh(*s.grid, points, triangles, quads, /*isovalue=*/0.0);
  s.vertices.reserve(points.size());
  for (const auto& v : points) s.vertices.emplace_back(v.x(), v.y(), v.z());
  s.polygons = triangles.size() + quads.size();
  return s;
}

double mean_distance_to(const std::vector<openvdb::Vec3R>& points, const LiquidSurface& to) {
  if (points.empty() || to.vertices.empty()) return std::nan("");
  auto csp = openvdb::tools::ClosestSurfacePoint<openvdb::FloatGrid>::create(*to.grid, 0.0f);
  if (!csp) return std::nan("");
  std::vector<float> d;
  if (!csp->search(points, d) || d.size() != points.size()) return std::nan("");
  double sum = 0;
  for (float x : d) sum += x;
  return sum / static_cast<double>(d.size());
}

double symmetric_mean_distance(const LiquidSurface& a, const LiquidSurface& b) {
  return 0.5 * (mean_distance_to(a.vertices, b) + mean_distance_to(b.vertices, a));
}

}  // namespace decant::cli
