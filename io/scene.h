// @file scene.h
// @brief The scene file (JSON): the robot, the containers, the static obstacles, the
// liquid, the time grid, the planner's parameters and the outputs of one run.
//
// Format and defaults: README.md, "Scene format" (a complete example is
// bench/scenes/iiwa_bottle_glass.json). SI units (m, s, kg/m³, Pa·s), angles in radians,
// paths relative to the scene file. A pose is {"xyz": [x, y, z], "rpy": [roll, pitch, yaw]}
// (URDF convention: R = Rz(yaw)·Ry(pitch)·Rx(roll)), both optional.
//
// load_scene reads, checks and resolves a scene in one go: the URDF is loaded
// (io/urdf_loader), meshes are read (io/mesh_loader) and every container is analysed
// (planner/container_analysis: solid and cavity level sets, opening). Every problem found
// is collected — wrong types, out-of-range values, missing files, unknown links, a
// container without an opening, unknown fields — and thrown at the end as one SceneError,
// one line per problem: "FILE: /json/pointer: found …; expected …".
//
// A scene without "robot" is a simulation-only scene: static solids (boxes, meshes,
// containers such as an open tank) and liquid given as boxes or a container's cavity.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "kernels/error.h"
#include "kernels/triangle_mesh.h"
#include "planner/collision_spheres.h"
#include "planner/container_analysis.h"
#include "planner/container_shapes.h"
#include "planner/robot_model.h"

namespace decant::io {

struct SceneIssue {
  std::string pointer;  // JSON pointer of the field, e.g. "/liquid/viscosity"
  std::string message;  // "found -1 (a number); expected a positive viscosity (Pa·s)"
};

// All the problems of one scene file. what(): one line per issue, each starting with the
// file name and the JSON pointer.
class SceneError : public Error {
 public:
  SceneError(std::string file, std::vector<SceneIssue> issues);
  const std::string& file() const { return file_; }
  const std::vector<SceneIssue>& issues() const { return issues_; }

 private:
  std::string file_;
  std::vector<SceneIssue> issues_;
};

// How much liquid a container holds at the start.
struct FillSpec {
  enum class Kind { Fraction, Height, Particles };
  Kind kind = Kind::Fraction;  // "fill": {"fraction": 0.5} | {"height": 0.1} | {"particles": 60000}
  double value = 0.5;          // fraction of the cavity (0,1]; height (m, container frame); count
};

// A container: a mesh file or a generated shape, analysed (opening, cavity, level sets).
struct ContainerSpec {
  std::string name;                                   // for messages
  std::filesystem::path mesh;                         // absolute; empty when generated
  std::optional<planner::ContainerShapeParams> generated;
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();    // mesh only
  double voxel_size = 0.0;                            // analysis voxel (m); 0: automatic
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();  // world <- container (static ones)
  std::optional<FillSpec> fill;                       // liquid in its cavity at t = 0
  // Resolved by load_scene:
  kernels::TriangleMesh surface;                      // container frame
  std::optional<planner::ContainerGeometry> geometry; // opening, cavity, level sets
};

struct RobotSpec {
  std::filesystem::path urdf;                          // absolute
  std::vector<std::filesystem::path> package_paths;    // absolute, searched for package://
  Eigen::Isometry3d base_pose = Eigen::Isometry3d::Identity();  // world <- root link
  std::string end_effector;                            // the tip link that holds the source
  Eigen::Isometry3d grasp = Eigen::Isometry3d::Identity();      // end effector <- source container
  Eigen::VectorXd start;                               // q_1 (D); default zeros
  int max_spheres_per_link = 12;                       // for fitted spheres
  std::vector<planner::CollisionSphere> spheres;       // "spheres" override (empty: URDF/fitted)
  // Resolved by load_scene: base_pose and the tip are set on the model.
  planner::RobotModel model;
};

struct BoxSpec {
  std::string name;
  Eigen::Vector3d size = Eigen::Vector3d::Zero();              // full extents (m)
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();      // world <- box centre
};

struct MeshSpec {
  std::string name;
  std::filesystem::path file;                                  // absolute
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();      // world <- mesh frame
  kernels::TriangleMesh surface;                               // resolved, mesh frame
  kernels::MeshDefects defects;
};

struct LiquidSpec {
  double viscosity = 1e-3;       // dynamic viscosity μ (Pa·s); water at 20 °C
  double density = 1000.0;       // kg/m³
  double particle_spacing = 0.0; // m; 0: from particle_count, else 0.005
  long particle_count = 0;       // 0: from particle_spacing
  double flip_ratio = 0.95;      // FLIP/PIC blend (1 = pure FLIP)
  std::vector<BoxSpec> boxes;    // liquid regions given as boxes (simulation-only scenes)
};

struct TimeSpec {
  double duration = 15.0;   // T (s)
  double dt = 0.01;         // Δt (s)
  double phase1 = 6.0;      // T_P1 (s)
};

struct PlannerSpec {
  double hint_weight_pass1 = 1e3;  // w, pass 1 (§4.1)
  double hint_weight_pass2 = 0.1;  // w, pass 2
  int window = 21;                 // K: steps of the streamline window (§4.2); resting liquid must not fit (planner/streamline_analysis.h)
  double fit_epsilon = 0.0075;     // ε of the S2 window growth (m; paper: the particle radius)
  int max_iterations = 10;         // refinement iterations of Algorithm 1
  double stop_epsilon = 1e-3;      // stop when ‖Q_C(k-1) − Q_C(k)‖ < this (rad)
  double safety_margin = 0.01;     // ε of c_obs (m)
  double trust_weight = 0.0;       // w of c_trust = w/2 · mean over rows of ‖q_i − q^acc_i‖² around the accepted iterate
                                   // in refinement (planner/energies/trust_region.h, planner/acceptance.h); 0: the paper
  double guide_weight = 1000.0;    // w of c_guide* = w · mean miss distance (planner/energies/guidance.h)
  double accept_tolerance = 0.005; // τ of the acceptance rule, a fraction of the particles (planner/acceptance.h)
  double stop_outcome = 0.005;     // stop when an accepted step moves the fraction in the target by less (0: off)
  // The pour (planner/energies/tilt.h; tilt = angle of the container axis from up, rad).
  // Defaults: the paper (horizontal at P, phase 2 free, no spill guard).
  double pour_tilt = 1.5707963267948966;  // c_orient's tilt at P, (0, π)
  double end_tilt = 1.5707963267948966;   // c_tilt's tilt at N (default: pour_tilt), [0, π]
  double tilt_weight = 0.0;               // w of c_tilt (phase-2 schedule pour_tilt -> end_tilt)
  double hold_weight = 0.0;               // w of c_hold (c_hint over phase 2, initialization)
  double spill_tilt = 1.5707963267948966; // c_spill's largest tilt away from the target, (0, π)
  double spill_radius = 0.05;             // m: "near the target" for c_spill, > 0
  double spill_weight = 0.0;              // w of c_spill
};

struct OutputSpec {
  std::filesystem::path directory;  // absolute; default "<scene name>.out" beside the scene
  bool frames = true;               // liquid frames (VDB)
  int frame_every = 1;              // write every n-th step
  bool trajectory = true;           // CSV + JSON of the plan
};

struct Scene {
  std::filesystem::path file;              // absolute path of the scene file
  std::string name;                        // "name", default: the file's stem
  Eigen::Vector3d gravity{0, 0, -9.81};
  std::optional<RobotSpec> robot;          // none: simulation-only
  std::optional<ContainerSpec> source;     // O^d, held by the robot (grasp); has a fill
  std::optional<ContainerSpec> target;     // O^s_0, static, pose in the world
  std::vector<BoxSpec> boxes;              // static obstacles (e.g. the table)
  std::vector<MeshSpec> meshes;            // static obstacles from mesh files
  std::vector<ContainerSpec> containers;   // other static containers (e.g. an open tank)
  LiquidSpec liquid;
  TimeSpec time;
  PlannerSpec planner;
  OutputSpec outputs;

  // Every static obstacle as one triangle mesh in world coordinates (boxes, meshes, the
  // target and the static containers) — the input of the distance field.
  kernels::TriangleMesh static_obstacles_world() const;
};

struct SceneOptions {
  bool analyse_containers = true;  // false: skip the (slower) opening analysis
};

// Reads, checks and resolves `file`. Throws SceneError listing every problem.
Scene load_scene(const std::filesystem::path& file, const SceneOptions& options = {});

// The same from JSON text; `file` names it in messages and anchors relative paths.
Scene parse_scene(const std::string& json_text, const std::filesystem::path& file,
                  const SceneOptions& options = {});

// A JSON summary of what was resolved (what `decant scene` prints).
std::string describe_scene(const Scene& scene);

}  // namespace decant::io
