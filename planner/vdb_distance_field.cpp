// OpenVDB distance field of the static obstacles (see vdb_distance_field.h).
#include "planner/vdb_distance_field.h"

#include <openvdb/openvdb.h>
#include <openvdb/tree/ValueAccessor.h>

#include <algorithm>
#include <chrono>
#include <limits>
#include <cmath>

#include "kernels/error.h"
#include "kernels/mesh_level_set.h"

namespace decant::planner {

struct VdbDistanceField::Impl {
  openvdb::FloatGrid::Ptr grid;
  double voxel = 0, band = 0, seconds = 0;
};

namespace {
// The voxel values around one query point, read through one unregistered accessor (no
// lock, no registry: cheap to build per query, and the 8–32 reads mostly hit the cached
// leaf). Offsets −1..2 along each axis from the floor of the index-space point.
class Stencil {
 public:
  Stencil(const openvdb::FloatGrid& grid, const Eigen::Vector3d& p) : acc_(grid.constTree()) {
    std::fill(&cache_[0][0][0], &cache_[0][0][0] + 64, std::numeric_limits<double>::quiet_NaN());
    const openvdb::Vec3d x = grid.worldToIndex(openvdb::Vec3d(p.x(), p.y(), p.z()));
    for (int k = 0; k < 3; ++k) {
      const double f = std::floor(x[k]);
      base_[k] = static_cast<int>(f);
      w_[k] = x[k] - f;
    }
  }
  // Trilinear interpolation (BoxSampler's, in double) at the point shifted by (ox, oy, oz)
  // voxels, each in −1..1.
  double sample(int ox, int oy, int oz) {
    double c[2][2][2];
    for (int a = 0; a < 2; ++a)
      for (int b = 0; b < 2; ++b)
        for (int e = 0; e < 2; ++e) c[a][b][e] = value(ox + a, oy + b, oz + e);
    const double u = w_[0], v = w_[1], t = w_[2];
    auto lerp = [](double lo, double hi, double w) { return lo + (hi - lo) * w; };
    return lerp(lerp(lerp(c[0][0][0], c[0][0][1], t), lerp(c[0][1][0], c[0][1][1], t), v),
                lerp(lerp(c[1][0][0], c[1][0][1], t), lerp(c[1][1][0], c[1][1][1], t), v), u);
  }

 private:
  double value(int a, int b, int c) {
    double& slot = cache_[a + 1][b + 1][c + 1];
    if (std::isnan(slot))
      slot = acc_.getValue(openvdb::Coord(base_[0] + a, base_[1] + b, base_[2] + c));
    return slot;
  }
  openvdb::tree::ValueAccessor<const openvdb::FloatTree, /*IsSafe=*/false> acc_;
  int base_[3];
  double w_[3];
  double cache_[4][4][4];  // NaN: not read yet
};
}  // namespace

VdbDistanceField::VdbDistanceField(const kernels::TriangleMesh& mesh, const Options& o)
    : impl_(std::make_unique<Impl>()) {
  if (!(o.voxel_size > 0)) fail("distance field: voxel_size ", o.voxel_size, " m; expected > 0");
  if (!(o.max_distance > 2 * o.voxel_size))
    fail("distance field: max_distance ", o.max_distance, " m; expected more than two voxels (",
         2 * o.voxel_size, " m)");
  const auto t0 = std::chrono::steady_clock::now();
  impl_->grid = kernels::mesh_to_unsigned_distance(mesh, o.voxel_size, o.max_distance);
  impl_->voxel = o.voxel_size;
  impl_->band = o.max_distance;
  impl_->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

VdbDistanceField::~VdbDistanceField() = default;

double VdbDistanceField::distance(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
  const double h = impl_->voxel;
  // The band is only resolved one voxel short of its edge (the stencil needs neighbours).
  const double limit = impl_->band - 1.5 * h;
  Stencil st(*impl_->grid, p);
  const double d = st.sample(0, 0, 0);
  if (d >= limit) {
    if (gradient) gradient->setZero();
    return std::max(d, impl_->band);
  }
  if (gradient) {
    // Central differences of the interpolant over one voxel: a shift of h in world is a
    // shift of one voxel in index space, so the six samples reuse the stencil's reads.
    (*gradient)[0] = (st.sample(1, 0, 0) - st.sample(-1, 0, 0)) / (2 * h);
    (*gradient)[1] = (st.sample(0, 1, 0) - st.sample(0, -1, 0)) / (2 * h);
    (*gradient)[2] = (st.sample(0, 0, 1) - st.sample(0, 0, -1)) / (2 * h);
  }
  return std::max(d, 0.0);
}

double VdbDistanceField::lower_bound(const Eigen::Vector3d& a, double d_a,
                                     const Eigen::Vector3d& p) const {
  const double limit = impl_->band - 1.5 * impl_->voxel;
  return std::min(d_a, limit) - std::sqrt(3.0) * (p - a).norm();
}

double VdbDistanceField::max_distance() const { return impl_->band; }
double VdbDistanceField::voxel_size() const { return impl_->voxel; }
double VdbDistanceField::build_seconds() const { return impl_->seconds; }
std::size_t VdbDistanceField::active_voxels() const { return impl_->grid->activeVoxelCount(); }

}  // namespace decant::planner
