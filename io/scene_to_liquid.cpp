#include "io/scene_to_liquid.h"

#include <algorithm>
#include <cmath>

#include "kernels/error.h"
#include "kernels/level_set_vdb.h"
#include "kernels/mesh_level_set.h"
#include "kernels/seed.h"

namespace decant::io {
namespace {

engine::SolidModel solid(std::string name, openvdb::FloatGrid::ConstPtr grid, const Eigen::Isometry3d& pose) {
  engine::SolidModel s;
  s.name = std::move(name);
  s.level_set = kernels::level_set_from_grid(std::move(grid));
  s.poses = {kernels::Pose::from_isometry(pose)};
  return s;
}

// A container as the liquid grid sees it: walls grown outward so that none is thinner
// than the grid can hold (planner::simulation_solid says why).
engine::SolidModel container_solid(std::string name, const planner::ContainerGeometry& g,
                                   const Eigen::Isometry3d& pose, double h, const LiquidOptions& options) {
  engine::SolidModel s;
  s.name = std::move(name);
  s.level_set = planner::simulation_solid(g, h, options.wall_growth * h);
  s.poses = {kernels::Pose::from_isometry(pose)};
  return s;
}

// An upper bound of how far the grasped container reaches from the robot base: the sum of
// the joint offsets along the chain, the grasp offset and the container's size.
double robot_reach(const RobotSpec& r, const ContainerSpec& source) {
  const planner::RobotModel& m = r.model;
  double reach = 0.0;
  for (int link = m.tip_link; link >= 0 && m.links[link].parent_joint >= 0;) {
    const planner::Joint& j = m.joints[m.links[link].parent_joint];
    reach += j.origin.translation().norm();
    link = j.parent_link;
  }
  reach += r.grasp.translation().norm();
  reach += source.surface.bounds().sizes().norm();
  return reach;
}

}  // namespace

planner::LiquidSetup scene_to_liquid(const Scene& scene, const LiquidOptions& options) {
  const std::string where = scene.file.string();
  if (!scene.robot) fail(where, ": the planning loop needs a robot (/robot)");
  if (!scene.source || !scene.source->geometry) fail(where, ": the planning loop needs an analysed source container (/source)");
  if (!scene.target || !scene.target->geometry) fail(where, ": the planning loop needs an analysed target container (/target)");
  if (!scene.source->fill) fail(where, ": /source/fill: the source container holds no liquid");
  const planner::ContainerGeometry& src = *scene.source->geometry;
  const planner::ContainerGeometry& tgt = *scene.target->geometry;
  const FillSpec& fill = *scene.source->fill;

  // Fill height (container frame) and particle spacing.
  double height = src.rim_height;
  std::size_t max_count = 0;
  switch (fill.kind) {
    case FillSpec::Kind::Fraction: height = planner::fill_height(src, fill.value); break;
    case FillSpec::Kind::Height: height = std::min(fill.value, src.rim_height); break;
    case FillSpec::Kind::Particles: max_count = static_cast<std::size_t>(fill.value); break;
  }
  double spacing = scene.liquid.particle_spacing;
  if (spacing <= 0 && scene.liquid.particle_count > 0) {
    const double volume = planner::cavity_volume_below(src, height);
    spacing = std::cbrt(volume / static_cast<double>(scene.liquid.particle_count));
    max_count = static_cast<std::size_t>(scene.liquid.particle_count);
  }
  if (spacing <= 0) spacing = 0.005;
  const double h = options.voxel_size > 0 ? options.voxel_size : 2.0 * spacing;
  if (!(h > 0) || !std::isfinite(h)) fail(where, ": /liquid/particle_spacing: the voxel size ", h, " is not positive");

  auto model = std::make_shared<engine::FluidModel>();
  model->voxel_size = h;
  model->step_dt = scene.time.dt;
  model->density = scene.liquid.density;
  model->viscosity = scene.liquid.viscosity;
  model->flip_ratio = scene.liquid.flip_ratio;
  model->gravity = scene.gravity;

  // Solids: source (moved by the planner), target, obstacles.
  model->solids.push_back(container_solid(scene.source->name.empty() ? "source" : scene.source->name, src,
                                          Eigen::Isometry3d::Identity(), h, options));
  model->solids.push_back(container_solid(scene.target->name.empty() ? "target" : scene.target->name, tgt,
                                          scene.target->pose, h, options));
  Eigen::AlignedBox3d reachable = scene.static_obstacles_world().bounds();
  for (const BoxSpec& b : scene.boxes) {
    const Eigen::Vector3d half = 0.5 * b.size, pad = Eigen::Vector3d::Constant(3 * h);
    engine::SolidModel s;
    s.name = b.name.empty() ? "box" : b.name;
    s.level_set = kernels::LevelSet::from_function(
        [half](const Eigen::Vector3d& x) { return kernels::sdf::box(x, -half, half); }, -half - pad, half + pad, h);
    s.poses = {kernels::Pose::from_isometry(b.pose)};
    model->solids.push_back(std::move(s));
  }
  for (const MeshSpec& m : scene.meshes) {
    kernels::MeshLevelSetOptions o;
    o.voxel_size = h;
    kernels::MeshLevelSet ls = kernels::mesh_to_level_set(m.surface, o);
    model->solids.push_back(solid(m.name.empty() ? m.file.filename().string() : m.name, ls.grid, m.pose));
  }
  for (const ContainerSpec& c : scene.containers) {
    if (!c.geometry) fail(where, ": container '", c.name, "' was not analysed");
    model->solids.push_back(container_solid(c.name, *c.geometry, c.pose, h, options));
  }

  // Domain: walls around what the liquid can reach, a floor below the lowest obstacle.
  const Eigen::Vector3d base = scene.robot->base_pose.translation();
  const double reach = robot_reach(*scene.robot, *scene.source);
  reachable.extend(base - Eigen::Vector3d::Constant(reach));
  reachable.extend(base + Eigen::Vector3d::Constant(reach));
  Eigen::Vector3d lo = reachable.min(), hi = reachable.max();
  const Eigen::AlignedBox3d obstacles = scene.static_obstacles_world().bounds();
  lo.z() = (obstacles.isEmpty() ? base.z() : obstacles.min().z()) - 0.3;
  model->domain = Eigen::AlignedBox3d(lo, hi);
  model->validate();

  // Liquid in the source cavity, container frame.
  auto region = kernels::level_set_from_grid(planner::fill_region(src, height));
  kernels::SeedOptions so;
  so.max_count = max_count;
  std::vector<kernels::Vec3f> particles = kernels::seed_particles(
      [&](const Eigen::Vector3d& x) { return region->value(x); }, src.bounds, h, so);
  if (particles.empty())
    fail(where, ": /source/fill: no particle fits the source cavity at voxel ", h,
         " m (the liquid is finer than the grid can hold: lower /liquid/particle_spacing)");

  planner::LiquidSetup setup;
  setup.model = model;
  setup.source_solid = 0;
  setup.particles = std::move(particles);
  setup.source_cavity = kernels::level_set_from_grid(src.cavity);
  setup.target_cavity = kernels::level_set_from_grid(tgt.cavity);
  setup.target_pose = kernels::Pose::from_isometry(scene.target->pose);
  return setup;
}

}  // namespace decant::io
