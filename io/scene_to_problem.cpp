#include "io/scene_to_problem.h"

#include <memory>

#include "io/mesh_loader.h"
#include "kernels/error.h"
#include "planner/collision_spheres.h"
#include "planner/hint_target.h"
#include "planner/vdb_distance_field.h"

namespace decant::io {

planner::PouringProblem scene_to_problem(const Scene& scene, const ProblemOptions& options) {
  const std::string file = scene.file.string();
  if (!scene.robot) fail(file, ": /robot: missing; a planning problem needs a robot");
  if (!scene.source) fail(file, ": /source: missing; a planning problem needs a source container");
  if (!scene.target) fail(file, ": /target: missing; a planning problem needs a target container");
  if (!scene.source->geometry || !scene.target->geometry)
    fail(file, ": the containers were not analysed (load the scene with analyse_containers)");
  const RobotSpec& r = *scene.robot;

  planner::PouringProblem p;
  p.robot = r.model;
  if (!r.spheres.empty()) {
    p.spheres.spheres = r.spheres;
  } else {
    p.spheres = planner::robot_spheres(p.robot, r.max_spheres_per_link, load_mesh_surface);
  }
  const kernels::TriangleMesh& source_surface =
      scene.source->geometry->mesh.vertices.empty() ? scene.source->surface
                                                     : scene.source->geometry->mesh;
  for (auto& s : planner::container_spheres(source_surface, r.grasp, p.robot.tip_link,
                                            options.container_spheres))
    p.spheres.spheres.push_back(s);
  planner::build_self_collision_pairs(p.robot, p.spheres);

  planner::VdbDistanceField::Options fo;
  fo.voxel_size = options.field_voxel_size;
  fo.max_distance = options.field_band;
  p.field = std::make_shared<planner::VdbDistanceField>(scene.static_obstacles_world(), fo);

  p.tip_T_container = r.grasp;
  p.source_opening = scene.source->geometry->opening_centre;
  p.source_opening_frame = scene.source->geometry->opening_frame.linear();
  p.target_opening = scene.target->pose * scene.target->geometry->opening_centre;

  p.duration = scene.time.duration;
  p.dt = scene.time.dt;
  p.phase1_duration = scene.time.phase1;
  p.hint_weight_pass1 = scene.planner.hint_weight_pass1;
  p.hint_weight_pass2 = scene.planner.hint_weight_pass2;
  p.safety_margin = scene.planner.safety_margin;
  p.pour_tilt = scene.planner.pour_tilt;
  p.end_tilt = scene.planner.end_tilt;
  p.spill_tilt = scene.planner.spill_tilt;
  p.spill_radius = scene.planner.spill_radius;
  p.weights.tilt = scene.planner.tilt_weight;
  p.weights.hold = scene.planner.hold_weight;
  p.weights.spill = scene.planner.spill_weight;
  p.q1 = r.start.size() == 0 ? Eigen::VectorXd::Zero(p.robot.dofs()) : r.start;
  p.fill_limits_from_robot();
  try {
    p.validate();
    if (options.hint_above_target) p.hint_height = planner::hint_height_for_clearance(p).height;
  } catch (const Error& e) {
    fail(file, ": ", e.what());
  }
  return p;
}

planner::PouringProblem load_pouring_problem(const std::filesystem::path& scene_file,
                                             const ProblemOptions& options) {
  return scene_to_problem(load_scene(scene_file), options);
}

planner::LoopOptions loop_options_from_scene(const Scene& scene) {
  planner::LoopOptions lo;
  lo.max_iterations = scene.planner.max_iterations;
  lo.stop_delta = scene.planner.stop_epsilon;
  lo.trust_weight = scene.planner.trust_weight;
  lo.guide_weight = scene.planner.guide_weight;
  lo.accept_tolerance = scene.planner.accept_tolerance;
  lo.stop_outcome = scene.planner.stop_outcome;
  lo.streamline.window = scene.planner.window;
  lo.streamline.epsilon = scene.planner.fit_epsilon;
  lo.streamline.dt = scene.time.dt;
  lo.streamline.gravity = scene.gravity;
  try {
    lo.streamline.validate();
  } catch (const Error& e) {
    fail(scene.file.string(), ": /planner/window or /planner/fit_epsilon: ", e.what());
  }
  return lo;
}

}  // namespace decant::io
