// Watershed opening analysis and cavity level set (see container_analysis.h).
#include "planner/container_analysis.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <deque>
#include <limits>
#include <sstream>

#include "kernels/error.h"
#include "kernels/level_set_vdb.h"
#include "kernels/mesh_level_set.h"

namespace decant::planner {

namespace {

// A dense box of voxels [lo, lo + n).
struct Box {
  openvdb::Coord lo;
  int nx = 0, ny = 0, nz = 0;
  std::size_t size() const { return static_cast<std::size_t>(nx) * ny * nz; }
  std::size_t at(int i, int j, int k) const {
    return (static_cast<std::size_t>(k) * ny + j) * nx + i;
  }
  openvdb::Coord coord(int i, int j, int k) const { return lo + openvdb::Coord(i, j, k); }
};

constexpr std::uint8_t kSolid = 1, kVisited = 2, kCavity = 4, kMask = 8;

// The per-voxel value of the cavity level set (see build_cavity).
float heaviside_volume(float phi, double dx) {
  return static_cast<float>(std::clamp(0.5 - phi / dx, 0.0, 1.0));
}

}  // namespace

ContainerGeometry analyse_container(const kernels::TriangleMesh& mesh,
                                    const ContainerAnalysisOptions& opt) {
  const std::string name = opt.name.empty() ? std::string("container") : opt.name;
  if (mesh.empty()) fail(name, ": the container mesh has no triangles");
  ContainerGeometry g;
  g.mesh = mesh;
  g.bounds = mesh.bounds();
  const Eigen::Vector3d ext = g.bounds.sizes();
  double dx = opt.voxel_size;
  if (dx <= 0) dx = std::max(1e-3, std::cbrt(std::max(ext.prod(), 1e-12) / 4e6));
  g.voxel_size = dx;

  kernels::MeshLevelSetOptions lo;
  lo.voxel_size = dx;
  lo.exterior_width = 3;
  lo.interior_width = 3;
  lo.shell_half_thickness = opt.shell_half_thickness;
  kernels::MeshLevelSet ls = kernels::mesh_to_level_set(mesh, lo);
  g.solid = ls.grid;
  g.defects = ls.defects;
  g.shell = ls.shell;
  g.report = ls.report;

  // Dense voxel box around the mesh, padded so that its boundary is all outside.
  const int pad = 3;
  Box box;
  const openvdb::Coord cmin(static_cast<int>(std::floor(g.bounds.min().x() / dx)) - pad,
                            static_cast<int>(std::floor(g.bounds.min().y() / dx)) - pad,
                            static_cast<int>(std::floor(g.bounds.min().z() / dx)) - pad);
  const openvdb::Coord cmax(static_cast<int>(std::ceil(g.bounds.max().x() / dx)) + pad,
                            static_cast<int>(std::ceil(g.bounds.max().y() / dx)) + pad,
                            static_cast<int>(std::ceil(g.bounds.max().z() / dx)) + pad);
  box.lo = cmin;
  box.nx = cmax.x() - cmin.x() + 1;
  box.ny = cmax.y() - cmin.y() + 1;
  box.nz = cmax.z() - cmin.z() + 1;
  if (box.size() > 64u * 1024 * 1024)
    fail(name, ": ", box.nx, "x", box.ny, "x", box.nz, " voxels at ", dx,
         " m is too many for the opening analysis; expected a coarser voxel_size");
  std::vector<std::uint8_t> flag(box.size(), 0);
  std::vector<float> phi_s(box.size());
  {
    auto acc = g.solid->getConstAccessor();
    for (int k = 0; k < box.nz; ++k)
      for (int j = 0; j < box.ny; ++j)
        for (int i = 0; i < box.nx; ++i) {
          const float v = acc.getValue(box.coord(i, j, k));
          phi_s[box.at(i, j, k)] = v;
          // Solid for the flood when within half a voxel of the material, so that a
          // 6-connected path of empty voxels cannot slip through a thin wall.
          if (v < 0.5 * dx) flag[box.at(i, j, k)] |= kSolid;
        }
  }

  // Priority flood (bucket queue by z level): level = min over escape paths of the
  // highest z index on the path.
  std::vector<std::int32_t> level(box.size(), std::numeric_limits<std::int32_t>::max());
  std::vector<std::vector<std::uint32_t>> bucket(box.nz);
  auto push = [&](int i, int j, int k, int lv) {
    const std::size_t a = box.at(i, j, k);
    if (flag[a] & (kSolid | kVisited)) return;
    flag[a] |= kVisited;
    level[a] = std::max(lv, k);
    bucket[level[a]].push_back(static_cast<std::uint32_t>(a));
  };
  for (int k = 0; k < box.nz; ++k)
    for (int j = 0; j < box.ny; ++j)
      for (int i = 0; i < box.nx; ++i)
        if (i == 0 || j == 0 || k == 0 || i == box.nx - 1 || j == box.ny - 1 || k == box.nz - 1)
          push(i, j, k, k);
  const int di[6] = {1, -1, 0, 0, 0, 0}, dj[6] = {0, 0, 1, -1, 0, 0}, dk[6] = {0, 0, 0, 0, 1, -1};
  for (int lv = 0; lv < box.nz; ++lv) {
    for (std::size_t q = 0; q < bucket[lv].size(); ++q) {
      const std::size_t a = bucket[lv][q];
      const int i = static_cast<int>(a % box.nx), j = static_cast<int>((a / box.nx) % box.ny),
                k = static_cast<int>(a / (static_cast<std::size_t>(box.nx) * box.ny));
      for (int n = 0; n < 6; ++n) {
        const int ii = i + di[n], jj = j + dj[n], kk = k + dk[n];
        if (ii < 0 || jj < 0 || kk < 0 || ii >= box.nx || jj >= box.ny || kk >= box.nz) continue;
        push(ii, jj, kk, lv);
      }
    }
    std::vector<std::uint32_t>().swap(bucket[lv]);
  }

  // Basins: visited empty voxels below their water level. Keep the largest 6-connected one.
  std::vector<std::int32_t> comp(box.size(), -1);
  std::size_t best_size = 0;
  int best = -1, ncomp = 0;
  for (std::size_t a = 0; a < box.size(); ++a) {
    if (!(flag[a] & kSolid) && !(flag[a] & kVisited)) ++g.sealed_voxels;
    const int k = static_cast<int>(a / (static_cast<std::size_t>(box.nx) * box.ny));
    if ((flag[a] & kVisited) && level[a] > k && comp[a] < 0) {
      std::deque<std::size_t> q{a};
      comp[a] = ncomp;
      std::size_t count = 0;
      while (!q.empty()) {
        const std::size_t b = q.front();
        q.pop_front();
        ++count;
        const int i = static_cast<int>(b % box.nx), j = static_cast<int>((b / box.nx) % box.ny),
                  kb = static_cast<int>(b / (static_cast<std::size_t>(box.nx) * box.ny));
        for (int n = 0; n < 6; ++n) {
          const int ii = i + di[n], jj = j + dj[n], kk = kb + dk[n];
          if (ii < 0 || jj < 0 || kk < 0 || ii >= box.nx || jj >= box.ny || kk >= box.nz) continue;
          const std::size_t c = box.at(ii, jj, kk);
          if ((flag[c] & kVisited) && level[c] > kk && comp[c] < 0) {
            comp[c] = ncomp;
            q.push_back(c);
          }
        }
      }
      if (count > best_size) {
        best_size = count;
        best = ncomp;
      }
      ++ncomp;
    }
  }
  if (best < 0 || best_size < 8)
    fail(name, ": the container has no opening: no region of the outside drains into a "
         "cavity (", g.defects.describe(), "; ", g.sealed_voxels, " sealed voxels at ", dx,
         " m); expected an open container, upright with its opening towards +z");
  int spill = -1;
  for (std::size_t a = 0; a < box.size(); ++a)
    if (comp[a] == best) {
      flag[a] |= kCavity;
      spill = level[a];
    }

  // The opening: empty, non-cavity voxels directly above a cavity voxel.
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  std::size_t nopen = 0;
  for (int k = 1; k < box.nz; ++k)
    for (int j = 0; j < box.ny; ++j)
      for (int i = 0; i < box.nx; ++i) {
        const std::size_t a = box.at(i, j, k);
        if ((flag[a] & (kSolid | kCavity)) || !(flag[box.at(i, j, k - 1)] & kCavity)) continue;
        const openvdb::Coord c = box.coord(i, j, k);
        sum += Eigen::Vector3d(c.x(), c.y(), c.z()) * dx;
        ++nopen;
      }
  if (nopen == 0)
    fail(name, ": the cavity has no opening voxel above it; expected an open top");
  // The flood's solid reaches half a voxel above the material, so the spill level lies
  // half a voxel above the rim: the rim plane is a voxel below the opening layer's centres.
  g.rim_height = (box.lo.z() + spill - 1) * dx;
  g.opening_centre = sum / static_cast<double>(nopen);
  g.opening_centre.z() = g.rim_height;
  g.opening_area = static_cast<double>(nopen) * dx * dx;
  g.opening_frame = Eigen::Isometry3d::Identity();
  g.opening_frame.translation() = g.opening_centre;

  // Cavity level set: max(mask, −solid, z − rim). The mask (cavity voxels dilated by one)
  // only says where the cavity is; the walls and the rim plane give its boundary.
  for (int k = 0; k < box.nz; ++k)
    for (int j = 0; j < box.ny; ++j)
      for (int i = 0; i < box.nx; ++i) {
        const std::size_t a = box.at(i, j, k);
        if (!(flag[a] & kCavity)) continue;
        flag[a] |= kMask;
        for (int n = 0; n < 6; ++n) {
          const int ii = i + di[n], jj = j + dj[n], kk = k + dk[n];
          if (ii < 0 || jj < 0 || kk < 0 || ii >= box.nx || jj >= box.ny || kk >= box.nz) continue;
          flag[box.at(ii, jj, kk)] |= kMask;
        }
      }
  const float w = static_cast<float>(3 * dx);
  g.cavity = openvdb::FloatGrid::create(w);
  g.cavity->setTransform(openvdb::math::Transform::createLinearTransform(dx));
  g.cavity->setGridClass(openvdb::GRID_LEVEL_SET);
  g.cavity->setName("cavity");
  {
    auto acc = g.cavity->getAccessor();
    double vol = 0;
    for (int k = 0; k < box.nz; ++k)
      for (int j = 0; j < box.ny; ++j)
        for (int i = 0; i < box.nx; ++i) {
          const std::size_t a = box.at(i, j, k);
          if (!(flag[a] & kMask)) continue;
          const openvdb::Coord c = box.coord(i, j, k);
          float v = std::max({-w, -phi_s[a], static_cast<float>(c.z() * dx - g.rim_height)});
          v = std::min(v, w);
          vol += heaviside_volume(v, dx);
          if (std::abs(v) < w) acc.setValue(c, v);
          else if (v < 0) acc.setValueOff(c, -w);
        }
    g.cavity_volume = vol * dx * dx * dx;
  }
  std::ostringstream r;
  r << g.report << "; voxel " << dx * 1e3 << " mm";
  if (g.sealed_voxels) r << "; " << g.sealed_voxels << " sealed voxels ignored";
  if (ncomp > 1) r << "; " << ncomp - 1 << " smaller basins ignored";
  g.report = r.str();
  return g;
}

double cavity_volume_below(const ContainerGeometry& g, double z) {
  const double dx = g.voxel_size;
  double vol = 0;
  for (auto it = g.cavity->tree().cbeginValueAll(); it; ++it) {
    if (!it.isVoxelValue()) {
      // A tile inside: all of its voxels count, clipped at z.
      if (*it >= 0) continue;
      openvdb::CoordBBox b;
      it.getBoundingBox(b);
      for (int k = b.min().z(); k <= b.max().z(); ++k) {
        const double h = std::clamp(0.5 - (k * dx - z) / dx, 0.0, 1.0);
        vol += h * static_cast<double>(b.dim().x()) * b.dim().y();
      }
      continue;
    }
    const openvdb::Coord c = it.getCoord();
    const double phi = std::max(static_cast<double>(*it), c.z() * dx - z);
    vol += std::clamp(0.5 - phi / dx, 0.0, 1.0);
  }
  return vol * dx * dx * dx;
}

double fill_height(const ContainerGeometry& g, double fraction) {
  if (!(fraction > 0 && fraction <= 1))
    fail("fill fraction ", fraction, "; expected 0 < fraction <= 1");
  const double target = fraction * cavity_volume_below(g, g.rim_height + g.voxel_size);
  double lo = g.bounds.min().z(), hi = g.rim_height;
  for (int it = 0; it < 50; ++it) {
    const double mid = 0.5 * (lo + hi);
    (cavity_volume_below(g, mid) < target ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

openvdb::FloatGrid::Ptr fill_region(const ContainerGeometry& g, double z) {
  // The cavity grid keeps every voxel of its region explicit (it is not pruned), so a
  // pass over all voxel values sees the whole inside.
  const float w = g.cavity->background();
  const double dx = g.voxel_size;
  openvdb::FloatGrid::Ptr out = openvdb::FloatGrid::create(w);
  out->setTransform(g.cavity->transform().copy());
  out->setGridClass(openvdb::GRID_LEVEL_SET);
  out->setName("fill");
  auto acc = out->getAccessor();
  for (auto it = g.cavity->tree().cbeginValueAll(); it; ++it) {
    if (!it.isVoxelValue()) continue;
    const openvdb::Coord c = it.getCoord();
    const float v = std::min(std::max(*it, static_cast<float>(c.z() * dx - z)), w);
    if (std::abs(v) < w) acc.setValue(c, v);
    else if (v < 0) acc.setValueOff(c, -w);
  }
  return out;
}

std::shared_ptr<const kernels::LevelSet> simulation_solid(const ContainerGeometry& g, double voxel,
                                                          double thickness) {
  if (!(voxel > 0) || !(thickness >= 0)) fail("simulation_solid: voxel ", voxel, " and thickness ", thickness, "; expected > 0 and >= 0");
  const double dx = g.voxel_size;
  // Distances are needed `thickness` out from the surface plus the sampled level set's band.
  const double band = thickness + 4.0 * voxel;
  auto solid = kernels::level_set_from_grid(g.solid);
  auto cavity = kernels::level_set_from_grid(g.cavity);
  auto distance = kernels::level_set_from_grid(kernels::mesh_to_unsigned_distance(g.mesh, dx, band));
  kernels::LevelSet::Sampler s_solid(*solid), s_cavity(*cavity), s_distance(*distance);
  // The opening's column: the cavity's cross-section two analysis voxels below the rim
  // plane (inside the neck, below the rim plane's cap), extruded upward.
  const double z_cut = g.rim_height - 2.0 * dx;
  auto phi = [&](const Eigen::Vector3d& x) {
    // Beyond its narrow band the solid's grid holds its background: far from the walls.
    double phi_solid = s_solid.value(x);
    if (phi_solid >= 0.999 * solid->background()) phi_solid = 1e30;
    if (thickness == 0) return phi_solid;
    // Outside the material the distance to the walls is d — the true distance in the
    // cavity and the opening's column, where nothing grows; elsewhere the walls are
    // `thickness` nearer, and never above the rim plane.
    const double d = s_distance.value(x);
    const double phi_cavity = s_cavity.value(x);
    const double phi_column = x.z() > z_cut ? s_cavity.value(Eigen::Vector3d(x.x(), x.y(), z_cut)) : 1e30;
    if (std::min(phi_cavity, phi_column) < 0) return std::min(phi_solid, d);
    return std::min(phi_solid, std::max(d - thickness, x.z() - g.rim_height));
  };
  const Eigen::Vector3d pad = Eigen::Vector3d::Constant(thickness + 2.0 * voxel);
  return kernels::LevelSet::from_function(phi, g.bounds.min() - pad, g.bounds.max() + pad, voxel);
}

}  // namespace decant::planner
