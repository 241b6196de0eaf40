#include "kernels/level_set.h"

#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/SignedFloodFill.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "kernels/error.h"
#include "kernels/level_set_vdb.h"

namespace decant::kernels {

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

namespace {
openvdb::Vec3d to_index(const openvdb::FloatGrid& g, const Eigen::Vector3d& x) {
  return g.worldToIndex(openvdb::Vec3d(x.x(), x.y(), x.z()));
}
}  // namespace

struct LevelSet::Sampler::Impl {
  const openvdb::FloatGrid& grid;
  openvdb::FloatGrid::ConstAccessor acc;
  double voxel;
  // The leaf of the last lookup (its origin and values), or null: BoxSampler reads its 8
  // corners through the accessor one by one (8 cached-but-hashed tree walks); with the
  // corners in one leaf (7 times in 8 per axis) they are read from its buffer instead.
  // Measured (bench/pour_bench, bottle at 27k particles): the level-set samples of the
  // solid fractions and push-out were ~24% of the step's CPU time.
  const float* leaf_data = nullptr;
  openvdb::Coord leaf_origin{std::numeric_limits<openvdb::Int32>::max()};
};

LevelSet::Sampler::Sampler(const LevelSet& ls)
    : impl_(std::make_unique<Impl>(Impl{*ls.impl_->grid, ls.impl_->grid->getConstAccessor(), ls.voxel_})) {}
LevelSet::Sampler::~Sampler() = default;
LevelSet::Sampler::Sampler(Sampler&&) noexcept = default;

double LevelSet::Sampler::value(const Eigen::Vector3d& local) {
  // openvdb::tools::BoxSampler::sample, operation for operation (the result is bitwise the
  // same; tests/kernels/level_set_test.cpp checks it), with the 8 corner reads served from
  // the cached leaf when they all lie in it.
  Impl& m = *impl_;
  const openvdb::Vec3d in = to_index(m.grid, local);
  const openvdb::Coord ijk(static_cast<int>(std::floor(in[0])), static_cast<int>(std::floor(in[1])),
                           static_cast<int>(std::floor(in[2])));
  const openvdb::Vec3d uvw = in - openvdb::Vec3d(ijk[0], ijk[1], ijk[2]);
  float d[2][2][2];
  if ((ijk[0] & 7) != 7 && (ijk[1] & 7) != 7 && (ijk[2] & 7) != 7) {
    const openvdb::Coord origin(ijk[0] & ~7, ijk[1] & ~7, ijk[2] & ~7);
    if (origin != m.leaf_origin) {
      const auto* leaf = m.acc.probeConstLeaf(ijk);
      m.leaf_data = leaf ? leaf->buffer().data() : nullptr;
      m.leaf_origin = origin;
    }
    if (m.leaf_data) {
      const int o = ((ijk[0] & 7) << 6) | ((ijk[1] & 7) << 3) | (ijk[2] & 7);
      for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 2; ++b)
          for (int c = 0; c < 2; ++c) d[a][b][c] = m.leaf_data[o + (a << 6) + (b << 3) + c];
    } else {  // a tile: one value
      const float v = m.acc.getValue(ijk);
      for (auto& p : d)
        for (auto& q : p)
          for (float& r : q) r = v;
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
