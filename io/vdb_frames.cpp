// The one file of io/ that instantiates OpenVDB's point, rasterization and meshing templates
// (STYLE.md 9: heavy templates compile once).
#include "io/vdb_frames.h"

#include <openvdb/io/Archive.h>
#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>
#include <openvdb/points/PointConversion.h>
#include <openvdb/points/PointDataGrid.h>
#include <openvdb/tools/LevelSetUtil.h>
#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/ParticlesToLevelSet.h>
#include <openvdb/tools/PointIndexGrid.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <regex>
#include <set>

#include "io/atomic_file.h"
#include "kernels/error.h"

namespace decant::io {

namespace {

namespace vdb = openvdb;
namespace pts = openvdb::points;

constexpr int kFormatVersion = 1;
const std::set<std::string> kReserved = {"liquid", "particle_count", "surface", "robot_spheres"};

// Archive::write with a seekable stream is what io::File does; going through it lets the
// bytes go through write_file_atomically's stream (temporary name, then rename).
class StreamArchive : public vdb::io::Archive {
 public:
  void write_to(std::ostream& os, const vdb::GridCPtrVec& grids, const vdb::MetaMap& meta) const {
    Archive::write(os, grids, /*seekable=*/true, meta);
  }
};

// Largest power of two <= h: scaling by it is exact in binary floating point, so the
// voxel-local offsets OpenVDB stores (index - voxel centre, computed in double, kept as
// float32) rebuild the float32 world position bit for bit.
double power_of_two_below(double h) { return std::ldexp(1.0, static_cast<int>(std::floor(std::log2(h)))); }

bool finite3(const Vec3f& p) { return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]); }

// A particle list as tools::ParticlesToLevelSet wants it.
struct SphereList {
  using PosType = vdb::Vec3R;
  const std::vector<vdb::Vec3f>* p;
  std::size_t size() const { return p->size(); }
  void getPos(std::size_t n, vdb::Vec3R& xyz) const { xyz = (*p)[n]; }
};

vdb::Mat4d to_vdb(const Mat4& m) {
  // OpenVDB maps row vectors (p * M): its matrix is the transpose of ours.
  return vdb::Mat4d(m[0], m[4], m[8], m[12], m[1], m[5], m[9], m[13], m[2], m[6], m[10], m[14], m[3], m[7],
                    m[11], m[15]);
}

// A points grid and the index grid that mapped its positions to voxels; attributes are
// populated through the same index, so they land beside their positions.
struct PointsBuild {
  pts::PointDataGrid::Ptr grid;
  vdb::tools::PointIndexGrid::Ptr index;

  PointsBuild(const std::vector<vdb::Vec3f>& positions, double voxel, const std::string& name,
              const std::string& role) {
    const vdb::math::Transform::Ptr xf = vdb::math::Transform::createLinearTransform(voxel);
    pts::PointAttributeVector<vdb::Vec3f> wrapper(positions);
    index = vdb::tools::createPointIndexGrid<vdb::tools::PointIndexGrid>(wrapper, *xf);
    grid = pts::createPointDataGrid<pts::NullCodec, pts::PointDataGrid>(*index, wrapper, *xf);
    grid->setName(name);
    grid->insertMeta("decant_role", vdb::StringMetadata(role));
  }

  template <class T>
  void add(const std::string& name, const std::vector<T>& values) {
    pts::appendAttribute<T>(grid->tree(), name);
    pts::PointAttributeVector<T> vw(values);
    pts::populateAttribute<pts::PointDataTree, vdb::tools::PointIndexTree, pts::PointAttributeVector<T>>(
        grid->tree(), index->tree(), name, vw);
  }
};

}  // namespace

void write_frame(const std::filesystem::path& path, const FrameData& f, const FrameWriteOptions& o) {
  vdb::initialize();
  const FrameParticles& p = f.particles;
  const std::size_t n = p.position.size();
  DECANT_CHECK(p.velocity.size() == n && p.id.size() == n, "frame '", path.string(), "': ", n,
               " positions but ", p.velocity.size(), " velocities and ", p.id.size(), " ids (must be equal)");
  DECANT_CHECK(o.voxel_size > 0 && std::isfinite(o.voxel_size), "frame '", path.string(),
               "': voxel_size must be > 0, got ", o.voxel_size);
  const double h = power_of_two_below(o.voxel_size);

  std::vector<vdb::Vec3f> pos(n), vel(n);
  std::vector<std::int64_t> ids(p.id.begin(), p.id.end());
  vdb::Vec3d lo(0.0), hi(0.0);
  if (n) {
    lo = vdb::Vec3d(std::numeric_limits<double>::infinity());
    hi = -lo;
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (!finite3(p.position[i]) || !finite3(p.velocity[i]))
      fail("frame '", path.string(), "': particle ", i, " (id ", p.id[i], ") has a non-finite position or velocity");
    pos[i] = vdb::Vec3f(p.position[i][0], p.position[i][1], p.position[i][2]);
    vel[i] = vdb::Vec3f(p.velocity[i][0], p.velocity[i][1], p.velocity[i][2]);
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], static_cast<double>(pos[i][k]));
      hi[k] = std::max(hi[k], static_cast<double>(pos[i][k]));
    }
  }

  vdb::MetaMap meta;
  meta.insertMeta("decant_frame_version", vdb::Int32Metadata(kFormatVersion));
  meta.insertMeta("step", vdb::Int32Metadata(f.step));
  meta.insertMeta("time", vdb::DoubleMetadata(f.time));
  meta.insertMeta("particle_count", vdb::Int64Metadata(static_cast<std::int64_t>(n)));
  meta.insertMeta("bounds_min", vdb::Vec3DMetadata(lo));
  meta.insertMeta("bounds_max", vdb::Vec3DMetadata(hi));
  meta.insertMeta("voxel_size", vdb::DoubleMetadata(o.voxel_size));

  vdb::GridCPtrVec grids;
  PointsBuild points(pos, h, "liquid", "particles");
  points.add("v", vel);
  points.add("id", ids);
  pts::PointDataGrid::Ptr liquid = points.grid;
  for (auto it = meta.beginMeta(); it != meta.endMeta(); ++it) liquid->insertMeta(it->first, *it->second);
  grids.push_back(liquid);

  if (o.count_grid) {
    auto count = vdb::FloatGrid::create(0.0f);
    count->setTransform(vdb::math::Transform::createLinearTransform(o.voxel_size));
    count->setName("particle_count");
    count->setGridClass(vdb::GRID_FOG_VOLUME);
    count->insertMeta("decant_role", vdb::StringMetadata("particle_count"));
    auto acc = count->getAccessor();
    for (const vdb::Vec3f& q : pos) {
      const vdb::Coord ijk = count->transform().worldToIndexCellCentered(vdb::Vec3d(q));
      acc.setValue(ijk, acc.getValue(ijk) + 1.0f);
    }
    grids.push_back(count);
  }

  if (o.surface && n) {
    const double r = o.surface_radius > 0 ? o.surface_radius : o.voxel_size;
    const double sv = o.surface_voxel_size > 0 ? o.surface_voxel_size : r / 2;
    DECANT_CHECK(r / sv >= 1.5, "frame '", path.string(), "': surface_radius ", r,
                 " must be at least 1.5 surface voxels (", sv, ") or ParticlesToLevelSet drops every particle");
    auto ls = vdb::createLevelSet<vdb::FloatGrid>(sv, o.half_width);
    vdb::tools::ParticlesToLevelSet<vdb::FloatGrid> raster(*ls);
    raster.rasterizeSpheres(SphereList{&pos}, r);
    raster.finalize(/*prune=*/true);
    ls->setName("surface");
    ls->insertMeta("decant_role", vdb::StringMetadata("surface"));
    ls->insertMeta("radius", vdb::DoubleMetadata(r));
    grids.push_back(ls);
  }

  std::set<std::string> names;
  for (const FrameSolid& s : f.solids) {
    DECANT_CHECK(!s.name.empty() && !kReserved.count(s.name), "frame '", path.string(), "': solid name '", s.name,
                 "' is empty or reserved (liquid, particle_count, surface, robot_spheres)");
    DECANT_CHECK(names.insert(s.name).second, "frame '", path.string(), "': two solids are named '", s.name, "'");
    if (s.level_set) {
      auto given = vdb::gridConstPtrCast<vdb::FloatGrid>(s.level_set);
      DECANT_CHECK(given, "frame '", path.string(), "': solid '", s.name, "' level_set is a ",
                   s.level_set->valueType(), " grid, expected a float level set");
      vdb::math::Transform::Ptr xf = given->transform().copy();
      xf->postMult(to_vdb(s.pose));
      // A new grid object sharing the tree: name, metadata and transform are its own.
      auto placed = vdb::ConstPtrCast<vdb::FloatGrid>(vdb::gridConstPtrCast<vdb::FloatGrid>(
          given->copyGridReplacingTransform(xf)));
      placed->setName(s.name);
      placed->insertMeta("decant_role", vdb::StringMetadata("solid"));
      grids.push_back(placed);
      continue;
    }
    const double sv = o.solid_voxel_size > 0 ? o.solid_voxel_size : o.voxel_size;
    std::vector<vdb::Vec3s> verts;
    verts.reserve(s.vertices.size());
    for (const Vec3f& v : s.vertices) verts.emplace_back(v[0], v[1], v[2]);
    std::vector<vdb::Vec3I> tris;
    tris.reserve(s.triangles.size());
    for (const Triangle& t : s.triangles) {
      for (int k = 0; k < 3; ++k)
        DECANT_CHECK(t[k] >= 0 && static_cast<std::size_t>(t[k]) < verts.size(), "frame '", path.string(),
                     "': solid '", s.name, "' has triangle index ", t[k], " outside its ", verts.size(), " vertices");
      tris.emplace_back(t[0], t[1], t[2]);
    }
    auto local = vdb::math::Transform::createLinearTransform(sv);
    auto ls = vdb::tools::meshToLevelSet<vdb::FloatGrid>(*local, verts, tris, static_cast<float>(o.half_width));
    ls->transform().postMult(to_vdb(s.pose));
    ls->setName(s.name);
    ls->insertMeta("decant_role", vdb::StringMetadata("solid"));
    grids.push_back(ls);
  }

  if (!f.spheres.empty()) {
    std::vector<vdb::Vec3f> centres;
    std::vector<float> radii;
    double rmax = 0;
    for (const FrameSphere& s : f.spheres) {
      DECANT_CHECK(finite3(s.centre) && std::isfinite(s.radius) && s.radius > 0, "frame '", path.string(),
                   "': a robot sphere has a non-finite centre or a radius <= 0 (", s.radius, ")");
      centres.emplace_back(s.centre[0], s.centre[1], s.centre[2]);
      radii.push_back(s.radius);
      rmax = std::max(rmax, static_cast<double>(s.radius));
    }
    const double sh = power_of_two_below(std::max(rmax, 1e-3));
    PointsBuild spheres(centres, sh, "robot_spheres", "robot_spheres");
    spheres.add("pscale", radii);
    grids.push_back(spheres.grid);
  }

  write_file_atomically(path, [&](std::ostream& os) {
    try {
      StreamArchive().write_to(os, grids, meta);
    } catch (const vdb::Exception& e) {
      fail("frame '", path.string(), "': OpenVDB could not write it: ", e.what());
    }
  });
}

Frame read_frame(const std::filesystem::path& path, const FrameReadOptions& o) {
  vdb::initialize();
  if (!std::filesystem::is_regular_file(path)) fail("frame file '", path.string(), "' does not exist");
  Frame out;
  vdb::GridPtrVecPtr grids;
  vdb::MetaMap::Ptr meta;
  try {
    vdb::io::File file(path.string());
    file.open(/*delayLoad=*/false);
    grids = file.getGrids();
    meta = file.getMetadata();
    file.close();
  } catch (const vdb::Exception& e) {
    fail("frame file '", path.string(), "' is not a readable OpenVDB file: ", e.what());
  }

  auto meta_or = [&](const char* key, auto fallback) {
    using T = decltype(fallback);
    if (auto m = meta->getMetadata<vdb::TypedMetadata<T>>(key)) return m->value();
    return fallback;
  };
  out.step = meta_or("step", std::int32_t{0});
  out.time = meta_or("time", 0.0);
  out.voxel_size = meta_or("voxel_size", 0.0);
  const vdb::Vec3d lo = meta_or("bounds_min", vdb::Vec3d(0.0)), hi = meta_or("bounds_max", vdb::Vec3d(0.0));
  out.bounds_min = {lo[0], lo[1], lo[2]};
  out.bounds_max = {hi[0], hi[1], hi[2]};

  pts::PointDataGrid::Ptr liquid;
  for (const vdb::GridBase::Ptr& g : *grids) {
    const std::string role = g->metaValue<std::string>("decant_role");
    if (g->getName() == "liquid") liquid = vdb::gridPtrCast<pts::PointDataGrid>(g);
    if (role == "surface") out.has_surface = true;
    if (role == "robot_spheres") {
      auto sg = vdb::gridPtrCast<pts::PointDataGrid>(g);
      if (!sg) fail("frame file '", path.string(), "': grid 'robot_spheres' is not a points grid");
      for (auto leaf = sg->tree().cbeginLeaf(); leaf; ++leaf) {
        pts::AttributeHandle<vdb::Vec3f> ph(leaf->constAttributeArray("P"));
        pts::AttributeHandle<float> rh(leaf->constAttributeArray("pscale"));
        for (auto it = leaf->beginIndexOn(); it; ++it) {
          const vdb::Vec3d w = sg->transform().indexToWorld(it.getCoord().asVec3d() + vdb::Vec3d(ph.get(*it)));
          out.spheres.push_back({Vec3f{float(w[0]), float(w[1]), float(w[2])}, rh.get(*it)});
        }
      }
    }
    if (role == "solid") {
      out.solid_names.push_back(g->getName());
      if (o.solid_meshes) {
        auto ls = vdb::gridPtrCast<vdb::FloatGrid>(g);
        if (!ls) fail("frame file '", path.string(), "': solid grid '", g->getName(), "' is not a float grid");
        std::vector<vdb::Vec3s> points;
        std::vector<vdb::Vec3I> tris;
        std::vector<vdb::Vec4I> quads;
        vdb::tools::volumeToMesh(*ls, points, tris, quads, 0.0);
        FrameMesh m;
        m.name = g->getName();
        m.vertices.reserve(points.size());
        for (const vdb::Vec3s& q : points) m.vertices.push_back({q[0], q[1], q[2]});
        // OpenVDB's faces wind the other way round from outward normals by our
        // convention; winding is irrelevant to the renderer (two-sided lighting).
        for (const vdb::Vec3I& t : tris) m.triangles.push_back({int(t[0]), int(t[1]), int(t[2])});
        for (const vdb::Vec4I& q : quads) {
          m.triangles.push_back({int(q[0]), int(q[1]), int(q[2])});
          m.triangles.push_back({int(q[0]), int(q[2]), int(q[3])});
        }
        out.solids.push_back(std::move(m));
      }
    }
  }
  if (!liquid) fail("frame file '", path.string(), "' has no points grid named 'liquid' (not a decant frame?)");

  try {
    const auto& tree = liquid->tree();
    auto first = tree.cbeginLeaf();
    if (first) {
      const auto& desc = first->attributeSet().descriptor();
      for (const char* a : {"v", "id"})
        if (desc.find(a) == pts::AttributeSet::INVALID_POS)
          fail("frame file '", path.string(), "': the 'liquid' points have no '", a, "' attribute");
    }
    const auto& xf = liquid->transform();
    for (auto leaf = tree.cbeginLeaf(); leaf; ++leaf) {
      pts::AttributeHandle<vdb::Vec3f> ph(leaf->constAttributeArray("P"));
      pts::AttributeHandle<vdb::Vec3f> vh(leaf->constAttributeArray("v"));
      pts::AttributeHandle<std::int64_t> ih(leaf->constAttributeArray("id"));
      for (auto it = leaf->beginIndexOn(); it; ++it) {
        const vdb::Vec3d w = xf.indexToWorld(it.getCoord().asVec3d() + vdb::Vec3d(ph.get(*it)));
        const vdb::Vec3f v = vh.get(*it);
        out.position.push_back({float(w[0]), float(w[1]), float(w[2])});
        out.velocity.push_back({v[0], v[1], v[2]});
        out.id.push_back(ih.get(*it));
      }
    }
  } catch (const vdb::Exception& e) {
    fail("frame file '", path.string(), "': reading the 'liquid' points failed: ", e.what());
  }

  // Voxel order -> id order.
  std::vector<std::size_t> order(out.id.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return out.id[a] < out.id[b]; });
  auto permute = [&](auto& v) {
    std::remove_reference_t<decltype(v)> sorted(v.size());
    for (std::size_t i = 0; i < order.size(); ++i) sorted[i] = v[order[i]];
    v.swap(sorted);
  };
  permute(out.position);
  permute(out.velocity);
  permute(out.id);
  return out;
}

std::filesystem::path frame_path(const std::filesystem::path& dir, int step) {
  DECANT_CHECK(step >= 0, "frame step must be >= 0, got ", step);
  char name[32];
  std::snprintf(name, sizeof name, "frame_%06d.vdb", step);
  return dir / name;
}

std::vector<FrameFile> list_frames(const std::filesystem::path& dir) {
  if (!std::filesystem::is_directory(dir)) fail("frame directory '", dir.string(), "' does not exist");
  static const std::regex re(R"(frame_(\d+)\.vdb)");
  std::vector<FrameFile> out;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    std::smatch m;
    const std::string name = e.path().filename().string();
    if (e.is_regular_file() && std::regex_match(name, m, re)) out.push_back({std::stoi(m[1].str()), e.path()});
  }
  std::sort(out.begin(), out.end(), [](const FrameFile& a, const FrameFile& b) { return a.step < b.step; });
  return out;
}

}  // namespace decant::io
