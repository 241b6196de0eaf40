#include "engine/scenes.h"

#include "kernels/level_set.h"
#include "kernels/seed.h"

namespace decant::engine {

SceneSetup dam_break(double voxel) {
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = voxel;
  model->step_dt = 1.0 / 60.0;
  model->domain = Eigen::AlignedBox3d(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(3.0, 1.5, 2.0));
  const Eigen::AlignedBox3d a(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.5, 1.125, 0.75));
  const Eigen::AlignedBox3d b(Eigen::Vector3d(2.5, 0.375, 0), Eigen::Vector3d(3.0, 1.5, 0.75));
  auto pa = kernels::seed_particles([&](const Eigen::Vector3d& x) { return kernels::sdf::box(x, a.min(), a.max()); }, a, voxel);
  auto pb = kernels::seed_particles([&](const Eigen::Vector3d& x) { return kernels::sdf::box(x, b.min(), b.max()); }, b, voxel);
  pa.insert(pa.end(), pb.begin(), pb.end());
  FluidState state = make_state(*model, std::move(pa));
  return {model, std::move(state)};
}

SceneSetup tank(double voxel, const Eigen::Vector3d& size, double depth) {
  auto model = std::make_shared<FluidModel>();
  model->voxel_size = voxel;
  model->domain = Eigen::AlignedBox3d(Eigen::Vector3d::Zero(), size);
  const Eigen::AlignedBox3d r(Eigen::Vector3d::Zero(), Eigen::Vector3d(size.x(), size.y(), depth));
  auto p = kernels::seed_particles([&](const Eigen::Vector3d& x) { return kernels::sdf::box(x, r.min(), r.max()); }, r, voxel);
  FluidState state = make_state(*model, std::move(p));
  return {model, std::move(state)};
}

}  // namespace decant::engine
