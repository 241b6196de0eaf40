// Scene files: the bundled planning scene, defaults, simulation-only scenes, and bad
// scenes — each problem with its own message naming the file and the JSON pointer.
#include "io/scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "io/mesh_loader.h"
#include "io/scene_to_problem.h"
#include "planner/collision_spheres.h"
#include "planner/vdb_distance_field.h"
#include "tests/temp_dir.h"

namespace fs = std::filesystem;
using namespace decant;

namespace {

const fs::path kBundled = fs::path(DECANT_SOURCE_DIR) / "bench/scenes/iiwa_bottle_glass.json";
// This process's scratch directory, removed at exit (each test runs in its own process).
const fs::path& scratch() {
  static const decant::test::TempDir dir("scene_test");
  return dir.path();
}

fs::path write(const std::string& name, const std::string& text) {
  std::ofstream(scratch() / name) << text;
  return scratch() / name;
}

std::string urdf() {
  return (fs::path(DECANT_TEST_DATA_DIR) / "robots/iiwa14-drake/iiwa14_spheres_collision.urdf").string();
}

// A valid planning scene with one field replaced by `patch` (a JSON merge patch).
std::string planning_scene(const std::string& robot_extra = "", const std::string& rest = "") {
  return R"({
    "robot": {"urdf": ")" + urdf() + R"(", "end_effector": "iiwa_link_7")" + robot_extra + R"(},
    "source": {"generated": {"shape": "bottle"}, "fill": {"fraction": 0.5}},
    "target": {"generated": {"shape": "glass"}, "pose": {"xyz": [0.6, -0.3, 0]}},
    "obstacles": {"boxes": [{"name": "table", "size": [0.8, 1.2, 0.05], "pose": {"xyz": [0.7, 0, -0.025]}}]})" +
         rest + "}";
}

io::SceneOptions quick() {
  io::SceneOptions o;
  o.analyse_containers = false;
  return o;
}

// Expects a SceneError with an issue at `pointer` whose message contains `what`.
void expect_issue(const fs::path& f, const std::string& pointer, const std::string& what,
                  const io::SceneOptions& o = quick()) {
  try {
    io::load_scene(f, o);
    FAIL() << f << ": no error";
  } catch (const io::SceneError& e) {
    bool found = false;
    for (const auto& i : e.issues()) found = found || (i.pointer == pointer && i.message.find(what) != std::string::npos);
    EXPECT_TRUE(found) << "no issue at " << pointer << " containing '" << what << "' in:\n" << e.what();
    EXPECT_NE(std::string(e.what()).find(f.filename().string()), std::string::npos) << e.what();
  }
}

}  // namespace

TEST(Scene, DefaultsAreDocumentedValues) {
  const auto f = write("minimal.json", R"({"liquid": {"boxes": [{"size": [0.1, 0.1, 0.1]}]}})");
  const io::Scene s = io::load_scene(f);
  EXPECT_FALSE(s.robot.has_value());
  EXPECT_DOUBLE_EQ(s.liquid.viscosity, 1e-3);
  EXPECT_DOUBLE_EQ(s.liquid.density, 1000.0);
  EXPECT_DOUBLE_EQ(s.liquid.particle_spacing, 0.005);
  EXPECT_DOUBLE_EQ(s.liquid.flip_ratio, 0.95);
  EXPECT_DOUBLE_EQ(s.time.duration, 15.0);
  EXPECT_DOUBLE_EQ(s.time.dt, 0.01);
  EXPECT_DOUBLE_EQ(s.time.phase1, 6.0);
  EXPECT_DOUBLE_EQ(s.planner.hint_weight_pass1, 1e3);
  EXPECT_DOUBLE_EQ(s.planner.hint_weight_pass2, 0.1);
  EXPECT_EQ(s.gravity, Eigen::Vector3d(0, 0, -9.81));
  EXPECT_EQ(s.outputs.directory, scratch() / "minimal.out");
  EXPECT_EQ(s.name, "minimal");
}

// Simulation only: an open tank with liquid in its cavity, a box of liquid, a mesh solid.
TEST(Scene, SimulationOnlyScene) {
  const std::string mug = (fs::path(DECANT_TEST_DATA_DIR) / "containers/bullet3/mug.obj").string();
  const auto f = write("tank.json", R"({
    "obstacles": {"containers": [{"name": "tank", "generated": {"shape": "tank"}, "voxel_size": 0.004,
                                  "fill": {"height": 0.08}}],
                  "meshes": [{"mesh": ")" + mug + R"(", "pose": {"xyz": [0, 0, 0.1]}}]},
    "liquid": {"viscosity": 0.5, "boxes": [{"size": [0.05, 0.05, 0.05], "pose": {"xyz": [0, 0, 0.3]}}]},
    "time": {"duration": 2, "dt": 0.005}
  })");
  const io::Scene s = io::load_scene(f);
  ASSERT_EQ(s.containers.size(), 1u);
  ASSERT_TRUE(s.containers[0].geometry.has_value());
  // Tank: 0.28 x 0.28 inner, 0.19 deep (5 % : voxel 4 mm against 0.28 m walls).
  EXPECT_NEAR(s.containers[0].geometry->cavity_volume, 0.28 * 0.28 * 0.19, 0.05 * 0.28 * 0.28 * 0.19);
  EXPECT_EQ(s.meshes.size(), 1u);
  EXPECT_EQ(s.meshes[0].defects.open_edges, 24u);
  EXPECT_DOUBLE_EQ(s.liquid.viscosity, 0.5);
  EXPECT_GT(s.static_obstacles_world().triangles.size(), 800u);
}

// The bundled scene: the robot, the bottle in the gripper, the glass on the table; the
// start configuration holds the bottle upright (axis within 0.1° of vertical), above the
// table, and neither the robot's nor the bottle's spheres touch the table, the glass or
// each other.
TEST(SceneBundled, IiwaBottleGlassLoadsWithAPlausibleStart) {
  const io::Scene s = io::load_scene(kBundled);
  ASSERT_TRUE(s.robot && s.source && s.target);
  const auto& m = s.robot->model;
  EXPECT_EQ(m.dofs(), 7);
  EXPECT_EQ(m.links[m.tip_link].name, "iiwa_link_7");
  EXPECT_DOUBLE_EQ(s.liquid.viscosity, 0.01);
  ASSERT_TRUE(s.source->geometry && s.target->geometry);
  // Opening centres within one voxel of the generated shapes' rims.
  EXPECT_LT((s.source->geometry->opening_centre - Eigen::Vector3d(0, 0, 0.28)).norm(), s.source->geometry->voxel_size);
  EXPECT_LT((s.target->geometry->opening_centre - Eigen::Vector3d(0, 0, 0.10)).norm(), s.target->geometry->voxel_size);

  planner::RobotData d(m);
  planner::forward_kinematics(m, d, s.robot->start);
  const Eigen::Isometry3d bottle = d.link_pose[m.tip_link] * s.robot->grasp;
  EXPECT_GT(bottle.linear().col(2).z(), std::cos(0.1 * M_PI / 180));
  double lowest = 1e9;
  for (const auto& v : s.source->surface.vertices) lowest = std::min(lowest, (bottle * v).z());
  EXPECT_GT(lowest, 0.05);  // 5 cm above the table top (z = 0)

  planner::SphereSet set = planner::robot_spheres(m, s.robot->max_spheres_per_link, io::load_mesh_surface);
  const auto cs = planner::container_spheres(s.source->surface, s.robot->grasp, m.tip_link, 8);
  set.spheres.insert(set.spheres.end(), cs.begin(), cs.end());
  planner::build_self_collision_pairs(m, set);
  planner::VdbDistanceField::Options fo;
  fo.voxel_size = 0.01;
  fo.max_distance = 0.2;
  planner::VdbDistanceField field(s.static_obstacles_world(), fo);
  std::vector<Eigen::Vector3d> x;
  for (const auto& sp : set.spheres) x.push_back(d.link_pose[sp.link] * sp.centre);
  for (std::size_t i = 0; i < x.size(); ++i)
    EXPECT_GT(field.distance(x[i]) - set.spheres[i].radius, 0.0) << "sphere " << i << " on " << m.links[set.spheres[i].link].name;
  for (const auto& [a, b] : set.self_pairs)
    EXPECT_GT((x[a] - x[b]).norm() - set.spheres[a].radius - set.spheres[b].radius, 0.0)
        << m.links[set.spheres[a].link].name << " vs " << m.links[set.spheres[b].link].name;
  std::cout << set.spheres.size() << " spheres (" << cs.size() << " on the bottle), " << set.self_pairs.size()
            << " self pairs; distance field " << field.active_voxels() << " voxels in " << field.build_seconds() << " s\n";
}

TEST(Scene, MissingFile) {
  expect_issue(write("missing_urdf.json", R"({"robot": {"urdf": "no/such.urdf", "end_effector": "x"},
      "source": {"generated": {"shape": "bottle"}}, "target": {"generated": {"shape": "glass"}}})"),
               "/robot/urdf", "file not found");
  std::string text = planning_scene();
  const std::string glass = R"({"generated": {"shape": "glass"})";
  text.replace(text.find(glass), glass.size(), R"({"mesh": "gone.obj")");
  expect_issue(write("missing_mesh.json", text), "/target/mesh", "file not found");
  try {
    io::load_scene(scratch() / "no_scene_here.json");
    FAIL();
  } catch (const io::SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("scene file not found"), std::string::npos) << e.what();
  }
}

TEST(Scene, WrongType) {
  expect_issue(write("wrong_type.json", planning_scene("", R"(, "liquid": {"viscosity": "thick"})")),
               "/liquid/viscosity", "found \"thick\" (a string); expected a dynamic viscosity");
}

TEST(Scene, NegativeTimeStep) {
  expect_issue(write("negative_dt.json", planning_scene("", R"(, "time": {"dt": -0.01})")), "/time/dt",
               "found -0.01 (a number); expected a time step");
}

TEST(Scene, UnknownLink) {
  auto text = planning_scene();
  text.replace(text.find("iiwa_link_7"), 11, "iiwa_link_9");
  expect_issue(write("unknown_link.json", text), "/robot/end_effector", "found \"iiwa_link_9\": no such link");
}

TEST(Scene, ContainerWithoutAnOpening) {
  kernels::TriangleMesh closed = kernels::box_mesh({0.1, 0.1, 0.1});
  kernels::TriangleMesh inner = kernels::box_mesh({0.08, 0.08, 0.08});
  inner.flip();
  closed.append(inner);
  io::write_obj(scratch() / "closed_box.obj", closed);
  auto text = planning_scene();
  text.replace(text.find(R"({"generated": {"shape": "glass"})"), 32, R"({"mesh": "closed_box.obj", "voxel_size": 0.002)");
  io::SceneOptions full;
  expect_issue(write("no_opening.json", text), "/target/mesh", "has no opening", full);
}

// Every problem at once, not the first only; unknown fields are problems too.
TEST(Scene, AllProblemsAtOnce) {
  auto text = planning_scene(R"(, "start": [0, 0])", R"(, "liquid": {"viscosity": -1, "densty": 1000},
      "time": {"dt": -0.01, "duration": "long"}, "planner": {"window": 1})");
  try {
    io::load_scene(write("many.json", text), quick());
    FAIL();
  } catch (const io::SceneError& e) {
    std::set<std::string> ptrs;
    for (const auto& i : e.issues()) ptrs.insert(i.pointer);
    for (const char* p : {"/robot/start", "/liquid/viscosity", "/liquid/densty", "/time/dt", "/time/duration",
                          "/planner/window"})
      EXPECT_TRUE(ptrs.count(p)) << p << " missing in:\n" << e.what();
  }
}

// The acceptance rule's tolerance (planner/acceptance.h): default 0.5% of the particles,
// it reaches the loop's options, and a value outside [0, 1) is refused naming the field.
TEST(Scene, AcceptToleranceDefaultReachesTheLoopAndRange) {
  const io::Scene d = io::load_scene(write("accept_default.json", planning_scene()), quick());
  EXPECT_DOUBLE_EQ(d.planner.accept_tolerance, 0.005);
  const io::Scene s = io::load_scene(
      write("accept_0.json", planning_scene("", R"(, "planner": {"accept_tolerance": 0.02, "trust_weight": 7})")),
      quick());
  const planner::LoopOptions lo = io::loop_options_from_scene(s);
  EXPECT_DOUBLE_EQ(lo.accept_tolerance, 0.02);
  EXPECT_DOUBLE_EQ(lo.trust_weight, 7.0);
  expect_issue(write("accept_1.json", planning_scene("", R"(, "planner": {"accept_tolerance": 1})")),
               "/planner/accept_tolerance", "a fraction of the particles in [0, 1)");
  expect_issue(write("accept_neg.json", planning_scene("", R"(, "planner": {"accept_tolerance": -0.01})")),
               "/planner/accept_tolerance", "a fraction of the particles in [0, 1)");
}

// The pour terms (planner/energies/tilt.h): defaults are the paper's (horizontal at P,
// every extra weight 0); end_tilt follows pour_tilt unless given; each field reaches the
// problem; out-of-range tilts are refused with the field's pointer.
TEST(Scene, PourFieldsDefaultsAndRange) {
  {
    const io::Scene s = io::load_scene(write("pour_default.json", planning_scene()), quick());
    EXPECT_DOUBLE_EQ(s.planner.pour_tilt, M_PI / 2);
    EXPECT_DOUBLE_EQ(s.planner.end_tilt, M_PI / 2);
    EXPECT_EQ(s.planner.tilt_weight, 0.0);
    EXPECT_EQ(s.planner.hold_weight, 0.0);
    EXPECT_EQ(s.planner.spill_weight, 0.0);
    const io::Scene t = io::load_scene(
        write("pour_tilt_only.json", planning_scene("", R"(, "planner": {"pour_tilt": 2.0})")), quick());
    EXPECT_DOUBLE_EQ(t.planner.pour_tilt, 2.0);
    EXPECT_DOUBLE_EQ(t.planner.end_tilt, 2.0);
  }
  const io::Scene s = io::load_scene(
      write("pour_all.json", planning_scene("", R"(, "planner": {"pour_tilt": 1.8, "end_tilt": 2.4,
        "tilt_weight": 10, "hold_weight": 100, "spill_tilt": 0.9, "spill_radius": 0.03, "spill_weight": 5})")));
  const planner::PouringProblem p = io::scene_to_problem(s);
  EXPECT_DOUBLE_EQ(p.pour_tilt, 1.8);
  EXPECT_DOUBLE_EQ(p.end_tilt, 2.4);
  EXPECT_DOUBLE_EQ(p.spill_tilt, 0.9);
  EXPECT_DOUBLE_EQ(p.spill_radius, 0.03);
  EXPECT_DOUBLE_EQ(p.weights.tilt, 10);
  EXPECT_DOUBLE_EQ(p.weights.hold, 100);
  EXPECT_DOUBLE_EQ(p.weights.spill, 5);
  expect_issue(write("pour_tilt_pi.json", planning_scene("", R"(, "planner": {"pour_tilt": 3.2})")),
               "/planner/pour_tilt", "expected a tilt of the container axis from up in (0, π) rad");
  expect_issue(write("end_tilt_neg.json", planning_scene("", R"(, "planner": {"end_tilt": -0.1})")),
               "/planner/end_tilt", "in [0, π] rad");
  expect_issue(write("spill_radius_0.json", planning_scene("", R"(, "planner": {"spill_radius": 0})")),
               "/planner/spill_radius", "a radius > 0 (m)");
  expect_issue(write("tilt_weight_neg.json", planning_scene("", R"(, "planner": {"tilt_weight": -1})")),
               "/planner/tilt_weight", "a weight w >= 0");
}
