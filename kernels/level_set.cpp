#include "kernels/level_set.h"

#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/SignedFloodFill.h>

#include <algorithm>
#include <cmath>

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
};

LevelSet::Sampler::Sampler(const LevelSet& ls)
    : impl_(std::make_unique<Impl>(Impl{*ls.impl_->grid, ls.impl_->grid->getConstAccessor(), ls.voxel_})) {}
LevelSet::Sampler::~Sampler() = default;
LevelSet::Sampler::Sampler(Sampler&&) noexcept = default;

double LevelSet::Sampler::value(const Eigen::Vector3d& local) {
  return openvdb::tools::BoxSampler::sample(impl_->acc, to_index(impl_->grid, local));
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
