#include "kernels/level_set.h"

#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/SignedFloodFill.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "kernels/error.h"
#include "kernels/level_set_vdb.h"
#include "kernels/truncating_floor.h"

namespace decant::kernels {

SolidNodeCache& node_cache(const LevelSet& ls) { return *ls.impl().node_cache; }

LevelSet::LevelSet(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {
  const openvdb::FloatGrid& g = *impl_->grid;
  voxel_ = g.voxelSize()[0];
  background_ = g.background();
  openvdb::CoordBBox bb = g.evalActiveVoxelBoundingBox();
  if (bb.empty()) {
    bounds_ = Eigen::AlignedBox3d(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  } else {
    const openvdb::Vec3d a = g.indexToWorld(bb.min().asVec3d() - openvdb::Vec3d(0.5));
    const openvdb::Vec3d b = g.indexToWorld(bb.max().asVec3d() + openvdb::Vec3d(0.5));
    bounds_ = Eigen::AlignedBox3d(Eigen::Vector3d(std::min(a[0], b[0]), std::min(a[1], b[1]), std::min(a[2], b[2])),
                                  Eigen::Vector3d(std::max(a[0], b[0]), std::max(a[1], b[1]), std::max(a[2], b[2])));
  }
  build_slots();
}

void LevelSet::build_slots() {
  const openvdb::FloatGrid& g = *impl_->grid;
  // The map: worldToIndex is applyInverseMap, for an axis scale in * inv (+ translation:
  // (in - t) * inv), which to_index repeats operation for operation.
  const openvdb::math::MapBase::ConstPtr map = g.transform().baseMap();
  openvdb::Vec3d inv(0.0), t(0.0);
  if (map->isType<openvdb::math::UniformScaleMap>() || map->isType<openvdb::math::ScaleMap>()) {
    inv = static_cast<const openvdb::math::ScaleMap&>(*map).getInvScale();
    scale_map_ = true;
  } else if (map->isType<openvdb::math::UniformScaleTranslateMap>() || map->isType<openvdb::math::ScaleTranslateMap>()) {
    const auto& m = static_cast<const openvdb::math::ScaleTranslateMap&>(*map);
    inv = m.getInvScale();
    t = m.getTranslation();
    scale_map_ = true;
  }
  for (int a = 0; a < 3; ++a) {
    inv_scale_[static_cast<std::size_t>(a)] = inv[a];
    translation_[static_cast<std::size_t>(a)] = t[a];
  }
  const openvdb::FloatTree& tree = g.tree();
  openvdb::CoordBBox lb;
  if (!scale_map_ || tree.leafCount() == 0 || !tree.evalLeafBoundingBox(lb) || lb.empty()) return;
  // The leaves' slots and one slot beyond on every side.
  std::size_t n = 1;
  for (int a = 0; a < 3; ++a) {
    slot_lo_[static_cast<std::size_t>(a)] = (lb.min()[a] >> 3) - 1;
    slot_dim_[static_cast<std::size_t>(a)] = (lb.max()[a] >> 3) + 1 - slot_lo_[static_cast<std::size_t>(a)] + 1;
    n *= static_cast<std::size_t>(slot_dim_[static_cast<std::size_t>(a)]);
  }
  slot_leaf_.assign(n, nullptr);
  slot_tile_.assign(n, 0.0f);
  auto acc = g.getConstAccessor();
  auto slot = [&](int i, int j, int k) {
    return (static_cast<std::size_t>(i) * static_cast<std::size_t>(slot_dim_[1]) + static_cast<std::size_t>(j)) *
               static_cast<std::size_t>(slot_dim_[2]) + static_cast<std::size_t>(k);
  };
  for (int i = 0; i < slot_dim_[0]; ++i)
    for (int j = 0; j < slot_dim_[1]; ++j)
      for (int k = 0; k < slot_dim_[2]; ++k) {
        const openvdb::Coord o((slot_lo_[0] + i) * 8, (slot_lo_[1] + j) * 8, (slot_lo_[2] + k) * 8);
        const std::size_t s = slot(i, j, k);
        if (const auto* leaf = acc.probeConstLeaf(o)) {
          slot_leaf_[s] = leaf->buffer().data();
        } else {
          slot_tile_[s] = acc.getValue(o);  // a tile (8^3 or larger, aligned) or the background
        }
      }
  // The slope bound over every pair of axis neighbours in the region: inside a slot and
  // across its +a face (a tile is one value).
  auto at = [&](std::size_t s, int l) { return slot_leaf_[s] ? slot_leaf_[s][l] : slot_tile_[s]; };
  const int stride[3] = {64, 8, 1};
  double d[3] = {0, 0, 0};
  bool finite = true;
  auto take = [&](int a, float x, float y) {
    const double v = std::abs(static_cast<double>(x) - static_cast<double>(y));
    if (!std::isfinite(v)) finite = false;
    else d[a] = std::max(d[a], v);
  };
  for (int i = 0; i < slot_dim_[0]; ++i)
    for (int j = 0; j < slot_dim_[1]; ++j)
      for (int k = 0; k < slot_dim_[2]; ++k) {
        const std::size_t s = slot(i, j, k);
        const int c[3] = {i, j, k};
        for (int a = 0; a < 3; ++a) {
          if (slot_leaf_[s])
            for (int l = 0; l < 512; ++l)
              if (((l / stride[a]) & 7) != 7) take(a, slot_leaf_[s][l], slot_leaf_[s][l + stride[a]]);
          if (c[a] + 1 >= slot_dim_[static_cast<std::size_t>(a)]) continue;
          int nc[3] = {i, j, k};
          ++nc[a];
          const std::size_t t2 = slot(nc[0], nc[1], nc[2]);
          if (!slot_leaf_[s] && !slot_leaf_[t2]) {
            take(a, slot_tile_[s], slot_tile_[t2]);
            continue;
          }
          for (int l = 0; l < 512; ++l)
            if (((l / stride[a]) & 7) == 7) take(a, at(s, l), at(t2, l - 7 * stride[a]));
        }
      }
  if (finite) slope_ = Eigen::Vector3d(d[0], d[1], d[2]);
}

Eigen::Vector3d LevelSet::to_index(const Eigen::Vector3d& local) const {
  if (!scale_map_) {
    const openvdb::Vec3d in = impl_->grid->worldToIndex(openvdb::Vec3d(local.x(), local.y(), local.z()));
    return Eigen::Vector3d(in[0], in[1], in[2]);
  }
  return Eigen::Vector3d((local.x() - translation_[0]) * inv_scale_[0], (local.y() - translation_[1]) * inv_scale_[1],
                         (local.z() - translation_[2]) * inv_scale_[2]);
}

bool LevelSet::covers(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) const {
  if (slot_leaf_.empty()) return false;
  for (int a = 0; a < 3; ++a) {
    const std::size_t ax = static_cast<std::size_t>(a);
    // Cells floor(lo) .. floor(hi) + 1, as doubles first (a far point must not overflow).
    // Widened by 1e-3 voxel: a sample on the segment of lo and hi, rounded, stays inside.
    // truncating_floor where it is std::floor (|x| < 2^30), std::floor beyond (and for NaN).
    auto fl = [](double x) { return std::abs(x) < 1073741824.0 ? truncating_floor(x) : std::floor(x); };
    const double first = fl(lo[a] - 1e-3), last = fl(hi[a] + 1e-3) + 1;
    if (!(first >= 8.0 * slot_lo_[ax]) || !(last < 8.0 * (slot_lo_[ax] + slot_dim_[ax]))) return false;
  }
  return true;
}

std::shared_ptr<const LevelSet> level_set_from_grid(openvdb::FloatGrid::ConstPtr grid) {
  DECANT_CHECK(grid != nullptr, "level_set_from_grid: expected a grid, got null");
  DECANT_CHECK(grid->getGridClass() == openvdb::GRID_LEVEL_SET || grid->background() > 0,
               "level_set_from_grid: expected a level set (positive background), got background ",
               grid->background());
  DECANT_CHECK(grid->hasUniformVoxels(), "level_set_from_grid: expected uniform voxels");
  return std::make_shared<const LevelSet>(std::make_shared<LevelSet::Impl>(LevelSet::Impl{grid}));
}

std::shared_ptr<const LevelSet> LevelSet::from_function(const Function& f, const Eigen::Vector3d& lo,
                                                        const Eigen::Vector3d& hi, double voxel,
                                                        double half_width) {
  DECANT_CHECK(voxel > 0, "LevelSet::from_function: voxel size must be > 0, got ", voxel);
  DECANT_CHECK((hi.array() > lo.array()).all(), "LevelSet::from_function: empty box");
  const float bg = static_cast<float>(half_width * voxel);
  auto grid = openvdb::FloatGrid::create(bg);
  grid->setTransform(openvdb::math::Transform::createLinearTransform(voxel));
  grid->setGridClass(openvdb::GRID_LEVEL_SET);
  const int pad = static_cast<int>(std::ceil(half_width)) + 1;
  openvdb::Coord a(static_cast<int>(std::floor(lo.x() / voxel)) - pad, static_cast<int>(std::floor(lo.y() / voxel)) - pad,
                   static_cast<int>(std::floor(lo.z() / voxel)) - pad);
  openvdb::Coord b(static_cast<int>(std::ceil(hi.x() / voxel)) + pad, static_cast<int>(std::ceil(hi.y() / voxel)) + pad,
                   static_cast<int>(std::ceil(hi.z() / voxel)) + pad);
  auto acc = grid->getAccessor();
  for (int i = a.x(); i <= b.x(); ++i)
    for (int j = a.y(); j <= b.y(); ++j)
      for (int k = a.z(); k <= b.z(); ++k) {
        const double v = f(Eigen::Vector3d(i, j, k) * voxel);  // voxel centres at i*voxel
        if (std::abs(v) < bg) acc.setValue(openvdb::Coord(i, j, k), static_cast<float>(v));
      }
  openvdb::tools::signedFloodFill(grid->tree());
  return level_set_from_grid(grid);
}

struct LevelSet::Sampler::Impl {
  const LevelSet& ls;
  const openvdb::FloatGrid& grid;
  openvdb::FloatGrid::ConstAccessor acc;
  double voxel;
};

LevelSet::Sampler::Sampler(const LevelSet& ls)
    : impl_(std::make_unique<Impl>(Impl{ls, *ls.impl_->grid, ls.impl_->grid->getConstAccessor(), ls.voxel_})) {}
LevelSet::Sampler::~Sampler() = default;
LevelSet::Sampler::Sampler(Sampler&&) noexcept = default;

double LevelSet::Sampler::value(const Eigen::Vector3d& local) {
  // openvdb::tools::BoxSampler::sample, operation for operation (the result is bitwise the
  // same; tests/kernels/level_set_test.cpp checks it), with the 8 corners read from the
  // level set's slot table (the leaf's buffer, or the tile's value) instead of through the
  // accessor; points outside the table go through the accessor. Measured on the paper cup
  // mu 0.5 (700 steps, 2 threads): the leaf-cached sampler with its accessor probes, its
  // virtual map and its 8-lookup fallback at leaf edges (one sample in three) was 15% of
  // the pass's CPU time (perf), most of push-out's and the solid fractions'.
  Impl& m = *impl_;
  const LevelSet& ls = m.ls;
  const Eigen::Vector3d e = ls.to_index(local);
  const openvdb::Vec3d in(e.x(), e.y(), e.z());
  const openvdb::Coord ijk(static_cast<int>(truncating_floor(in[0])), static_cast<int>(truncating_floor(in[1])),
                           static_cast<int>(truncating_floor(in[2])));
  const openvdb::Vec3d uvw = in - openvdb::Vec3d(ijk[0], ijk[1], ijk[2]);
  float d[2][2][2];
  const int si = (ijk[0] >> 3) - ls.slot_lo_[0], sj = (ijk[1] >> 3) - ls.slot_lo_[1], sk = (ijk[2] >> 3) - ls.slot_lo_[2];
  // Both corner slots along every axis inside the table (unsigned: negative is outside).
  const bool inside = !ls.slot_leaf_.empty() && static_cast<unsigned>(si) < static_cast<unsigned>(ls.slot_dim_[0] - 1) &&
                      static_cast<unsigned>(sj) < static_cast<unsigned>(ls.slot_dim_[1] - 1) &&
                      static_cast<unsigned>(sk) < static_cast<unsigned>(ls.slot_dim_[2] - 1);
  if (inside) {
    const std::size_t dy = static_cast<std::size_t>(ls.slot_dim_[2]), dx = static_cast<std::size_t>(ls.slot_dim_[1]) * dy;
    const std::size_t s0 = static_cast<std::size_t>(si) * dx + static_cast<std::size_t>(sj) * dy + static_cast<std::size_t>(sk);
    if ((ijk[0] & 7) != 7 && (ijk[1] & 7) != 7 && (ijk[2] & 7) != 7) {
      if (const float* leaf = ls.slot_leaf_[s0]) {
        const int o = ((ijk[0] & 7) << 6) | ((ijk[1] & 7) << 3) | (ijk[2] & 7);
        for (int a = 0; a < 2; ++a)
          for (int b = 0; b < 2; ++b)
            for (int c = 0; c < 2; ++c) d[a][b][c] = leaf[o + (a << 6) + (b << 3) + c];
      } else {  // a tile: one value
        const float v = ls.slot_tile_[s0];
        for (auto& p : d)
          for (auto& q : p)
            for (float& r : q) r = v;
      }
    } else {  // the corners straddle slots: each from its own
      for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 2; ++b)
          for (int c = 0; c < 2; ++c) {
            const int x = ijk[0] + a, y = ijk[1] + b, z = ijk[2] + c;
            const std::size_t s = s0 + static_cast<std::size_t>((x >> 3) - (ijk[0] >> 3)) * dx +
                                  static_cast<std::size_t>((y >> 3) - (ijk[1] >> 3)) * dy +
                                  static_cast<std::size_t>((z >> 3) - (ijk[2] >> 3));
            const float* leaf = ls.slot_leaf_[s];
            d[a][b][c] = leaf ? leaf[((x & 7) << 6) | ((y & 7) << 3) | (z & 7)] : ls.slot_tile_[s];
          }
    }
  } else {
    openvdb::tools::BoxSampler::getValues(d, m.acc, ijk);
  }
  return openvdb::tools::BoxSampler::trilinearInterpolation(d, uvw);
}
Eigen::Vector3d LevelSet::Sampler::gradient(const Eigen::Vector3d& local) {
  const double e = impl_->voxel;
  Eigen::Vector3d g;
  for (int a = 0; a < 3; ++a) {
    Eigen::Vector3d p = local, m = local;
    p[a] += e;
    m[a] -= e;
    g[a] = (value(p) - value(m)) / (2 * e);
  }
  return g;
}

double LevelSet::value(const Eigen::Vector3d& local) const { return Sampler(*this).value(local); }
Eigen::Vector3d LevelSet::gradient(const Eigen::Vector3d& local) const {
  return Sampler(*this).gradient(local);
}

namespace sdf {
double box(const Eigen::Vector3d& x, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  const Eigen::Vector3d c = 0.5 * (lo + hi), e = 0.5 * (hi - lo);
  const Eigen::Vector3d q = (x - c).cwiseAbs() - e;
  return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
}
double hollow_box(const Eigen::Vector3d& x, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
                  double t) {
  const Eigen::Vector3d pad = Eigen::Vector3d::Constant(t);
  return std::max(box(x, lo - pad, hi + pad), -box(x, lo, hi));
}
double cup_cavity(const Eigen::Vector3d& x, double r, double ht) {
  // Cylinder of radius r, z in [0, ht], extended upwards past the rim so that the
  // opening is not a wall.
  const double dr = std::hypot(x.x(), x.y()) - r;
  const double dz = std::max(-x.z(), x.z() - ht);
  return std::hypot(std::max(dr, 0.0), std::max(dz, 0.0)) + std::min(std::max(dr, dz), 0.0);
}
double cup(const Eigen::Vector3d& x, double r, double ht, double t) {
  // Outer cylinder (radius r+t, z in [-t, ht]) minus the cavity extended above the rim.
  const double dr = std::hypot(x.x(), x.y()) - (r + t);
  const double dz = std::max(-(x.z() + t), x.z() - ht);
  const double outer = std::hypot(std::max(dr, 0.0), std::max(dz, 0.0)) + std::min(std::max(dr, dz), 0.0);
  const double dri = std::hypot(x.x(), x.y()) - r;
  const double dzi = -x.z();  // cavity open upwards: half-infinite cylinder z > 0
  const double cavity = std::hypot(std::max(dri, 0.0), std::max(dzi, 0.0)) + std::min(std::max(dri, dzi), 0.0);
  return std::max(outer, -cavity);
}
}  // namespace sdf

}  // namespace decant::kernels
