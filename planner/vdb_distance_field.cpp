// OpenVDB distance field of the static obstacles (see vdb_distance_field.h).
#include "planner/vdb_distance_field.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>

#include <chrono>

#include "kernels/error.h"
#include "kernels/mesh_level_set.h"

namespace decant::planner {

struct VdbDistanceField::Impl {
  openvdb::FloatGrid::Ptr grid;
  double voxel = 0, band = 0, seconds = 0;

  double value(const Eigen::Vector3d& p) const {
    const openvdb::Vec3d ijk = grid->worldToIndex(openvdb::Vec3d(p.x(), p.y(), p.z()));
    float v = 0;
    openvdb::tools::BoxSampler::sample(grid->tree(), ijk, v);
    return static_cast<double>(v);
  }
};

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
  const double d = impl_->value(p);
  if (d >= limit) {
    if (gradient) gradient->setZero();
    return std::max(d, impl_->band);
  }
  if (gradient) {
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d a = p, b = p;
      a[k] += h;
      b[k] -= h;
      (*gradient)[k] = (impl_->value(a) - impl_->value(b)) / (2 * h);
    }
  }
  return std::max(d, 0.0);
}

double VdbDistanceField::max_distance() const { return impl_->band; }
double VdbDistanceField::voxel_size() const { return impl_->voxel; }
double VdbDistanceField::build_seconds() const { return impl_->seconds; }
std::size_t VdbDistanceField::active_voxels() const { return impl_->grid->activeVoxelCount(); }

}  // namespace decant::planner
