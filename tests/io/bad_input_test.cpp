// Bad input, one case per defect (issue 10): every scene, URDF and mesh defect gives one
// clear error naming the file, the field and what was expected — never a crash, a hang or
// a silently wrong model. The same table drives the CLI test (tests/tools/bad_input_cli_test.cpp
// checks exit codes and that no output is left behind).
//
// Each case writes its files into a fresh folder, loads the scene (or the URDF / mesh
// alone) and asserts that the message contains the file's name and every `expect` string
// (the field, and the expectation). No tolerances: messages are matched as substrings.
#include <gtest/gtest.h>
#include <sys/fsuid.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "io/memory_budget.h"
#include "io/mesh_loader.h"
#include "io/scene.h"
#include "io/urdf_loader.h"
#include "kernels/error.h"
#include "tests/temp_dir.h"

namespace fs = std::filesystem;
using namespace decant;

namespace {

const fs::path kData = DECANT_TEST_DATA_DIR;
const std::string kUrdf = (kData / "robots/iiwa14-drake/iiwa14_spheres_collision.urdf").string();

// A valid planning scene; `robot` replaces the robot object's body after "urdf", `rest` is
// appended to the top-level object.
std::string scene(const std::string& rest = "", const std::string& urdf = kUrdf,
                  const std::string& source = R"({"generated": {"shape": "bottle"}, "fill": {"fraction": 0.5}})") {
  return R"({"robot": {"urdf": ")" + urdf + R"(", "end_effector": "iiwa_link_7"},
    "source": )" + source + R"(,
    "target": {"generated": {"shape": "glass"}, "pose": {"xyz": [0.6, -0.3, 0]}},
    "obstacles": {"boxes": [{"name": "table", "size": [0.8, 1.2, 0.05], "pose": {"xyz": [0.7, 0, -0.025]}}]})" +
         rest + "}";
}

// A URDF of one revolute joint between two links, with `joint` / `link2` replaceable.
std::string urdf(const std::string& joint_extra = R"(<limit lower="-1" upper="1" velocity="1" effort="1"/>)",
                 const std::string& link2 = R"(<link name="b"><collision><geometry><sphere radius="0.05"/></geometry></collision></link>)",
                 const std::string& axis = R"(<axis xyz="0 0 1"/>)", const std::string& origin = "") {
  return R"(<?xml version="1.0"?><robot name="two"><link name="a"/>)" + link2 +
         R"(<joint name="j" type="revolute"><parent link="a"/><child link="b"/>)" + axis + origin + joint_extra +
         "</joint></robot>";
}

enum class Load { Scene, Urdf, Mesh };

struct File {
  std::string name;
  std::string content;
};

struct Case {
  const char* name;
  Load load;
  std::vector<File> files;          // files[0] is what is loaded
  std::vector<std::string> expect;  // every one must appear in the message
};

// Scene cases load files[0] as a scene that may name the other files by their plain names
// (the folder is the scene's folder: relative paths resolve there).
std::vector<Case> cases() {
  const std::string tri_obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
  return {
      // --- scene JSON ----------------------------------------------------------------
      {"MalformedJson", Load::Scene, {{"s.json", "{\"liquid\": {\"density\": 1000,,}}"}},
       {"not valid JSON", "line 1, column", "\"density\"", "expected a JSON object"}},
      {"TruncatedJson", Load::Scene, {{"s.json", "{\"liquid\": {\"density\": "}},
       {"not valid JSON", "expected a JSON object"}},
      {"NaNLiteral", Load::Scene, {{"s.json", scene(R"(, "liquid": {"viscosity": NaN})")}},
       {"not valid JSON", "\"viscosity\": NaN", "no NaN/Infinity"}},
      {"OverflowingNumber", Load::Scene, {{"s.json", scene(R"(, "liquid": {"density": 1e999})")}},
       {"not valid JSON", "\"density\": 1e999", "numbers within"}},
      {"EmptyFile", Load::Scene, {{"s.json", ""}}, {"not valid JSON", "expected a JSON object"}},
      {"NotAnObject", Load::Scene, {{"s.json", "[1, 2, 3]"}}, {": /: found [1,2,3]", "expected an object"}},
      {"WrongType", Load::Scene, {{"s.json", scene(R"(, "liquid": {"density": "heavy"})")}},
       {"/liquid/density", "found \"heavy\" (a string)", "expected a density > 0"}},
      {"WrongTypeVector", Load::Scene, {{"s.json", scene(R"(, "gravity": [0, 0, "down"])")}},
       {"/gravity/2", "expected a number"}},
      {"NegativeViscosity", Load::Scene, {{"s.json", scene(R"(, "liquid": {"viscosity": -1})")}},
       {"/liquid/viscosity", "found -1", "expected a dynamic viscosity >= 0"}},
      {"NegativeTimeStep", Load::Scene, {{"s.json", scene(R"(, "time": {"dt": -0.01})")}},
       {"/time/dt", "expected a time step"}},
      {"NegativeBoxSize", Load::Scene, {{"s.json", scene(R"(, "liquid": {"boxes": [{"size": [0.1, -0.1, 0.1]}]})")}},
       {"/liquid/boxes/0/size", "expected [x, y, z] full extents in (0, 1000] m"}},
      {"InfiniteViaOverflowInVector", Load::Scene, {{"s.json", scene(R"(, "gravity": [0, 0, -1e400])")}},
       {"not valid JSON", "numbers within"}},
      {"ZeroBoxSize", Load::Scene, {{"s.json", scene(R"(, "liquid": {"boxes": [{"size": [0, 1, 1]}]})")}},
       {"/liquid/boxes/0/size", "expected [x, y, z] full extents in (0, 1000] m"}},
      {"HugeBoxSize", Load::Scene,
       {{"s.json", R"({"liquid": {"boxes": [{"size": [0.1, 0.1, 0.1]}]},
                      "obstacles": {"boxes": [{"size": [1e9, 1, 1]}]}})"}},
       {"/obstacles/boxes/0/size", "in (0, 1000] m"}},
      {"ZeroScale", Load::Scene,
       {{"s.json", scene(R"(, "obstacles": {"meshes": [{"mesh": "t.obj", "scale": [0, 1, 1]}]})")}, {"t.obj", tri_obj}},
       {"/obstacles/meshes/0/scale", "each in (0, 1000]"}},
      {"NegativeFill", Load::Scene,
       {{"s.json", scene("", kUrdf, R"({"generated": {"shape": "bottle"}, "fill": {"fraction": -0.5}})")}},
       {"/source/fill/fraction", "expected a fraction of the cavity in (0, 1]"}},
      {"TooManySteps", Load::Scene, {{"s.json", scene(R"(, "time": {"duration": 10, "dt": 1e-9, "phase1": 5})")}},
       {"/time/dt", "expected at most 1e6 steps"}},
      {"ParticleCountBeyondIds", Load::Scene, {{"s.json", scene(R"(, "liquid": {"particle_count": 10000000000000})")}},
       {"/liquid/particle_count", "expected an integer 0..4e9"}},
      {"WindowOverflowsInt", Load::Scene, {{"s.json", scene(R"(, "planner": {"window": 4294967299})")}},
       {"/planner/window", "expected a window K of 3..100000 steps"}},
      {"TinyAnalysisVoxel", Load::Scene,
       {{"s.json", scene("", kUrdf, R"({"generated": {"shape": "bottle"}, "voxel_size": 1e-6})")}},
       {"/source/voxel_size", "expected a voxel giving at most 4e8"}},
      {"UnknownField", Load::Scene, {{"s.json", scene(R"(, "liquid": {"viscosty": 0.01})")}},
       {"/liquid/viscosty", "unknown field; expected one of: viscosity"}},
      {"MissingUrdf", Load::Scene, {{"s.json", scene("", "no_such.urdf")}},
       {"/robot/urdf", "file not found", "expected a URDF file"}},
      {"UrdfIsAFolder", Load::Scene, {{"s.json", scene("", ".")}}, {"/robot/urdf", "file not found"}},
      {"MissingMesh", Load::Scene, {{"s.json", scene(R"(, "obstacles": {"meshes": [{"mesh": "gone.stl"}]})")}},
       {"/obstacles/meshes/0/mesh", "file not found", "expected an obstacle mesh"}},
      // --- URDF through the scene (the scene's field and the URDF's element) ------------
      {"MalformedUrdfXmlInScene", Load::Scene,
       {{"s.json", scene("", "bad.urdf")}, {"bad.urdf", "<robot name=\"x\"><link name=\"a\"></robot>"}},
       {"/robot/urdf", "bad.urdf", "not a valid URDF", "expected well-formed XML"}},
      {"UrdfWithoutJointsInScene", Load::Scene,
       {{"s.json", scene("", "one.urdf")},
        {"one.urdf", R"(<robot name="one"><link name="iiwa_link_7"/></robot>)"}},
       {"/robot/urdf", "one.urdf", "no movable joint", "expected at least one revolute"}},
      // --- URDF alone ----------------------------------------------------------------------
      {"UrdfNotXml", Load::Urdf, {{"r.urdf", "this is not xml"}}, {"not a valid URDF", "expected well-formed XML"}},
      {"UrdfEmpty", Load::Urdf, {{"r.urdf", ""}}, {"not a valid URDF"}},
      {"UrdfUnclosedTag", Load::Urdf, {{"r.urdf", "<robot name=\"x\"><link name=\"a\">"}}, {"not a valid URDF"}},
      {"UrdfNoLinks", Load::Urdf, {{"r.urdf", "<robot name=\"x\"></robot>"}}, {"not a valid URDF", "link"}},
      {"UrdfJointToMissingLink", Load::Urdf,
       {{"r.urdf", urdf("", R"(<link name="c"/>)")}}, {"not a valid URDF", "b"}},
      // Found by bench/fuzz/fuzz_urdf: urdfdom leaked its half-built tree on these.
      {"UrdfJointFromMissingLink", Load::Urdf,
       {{"r.urdf", R"(<robot name="x"><link name="a"/><link name="b"/><joint name="j" type="fixed"><parent link="zz"/><child link="b"/></joint></robot>)"}},
       {"not a valid URDF", "joint [j]: parent link [zz] is not a <link>"}},
      {"UrdfJointCycle", Load::Urdf,
       {{"r.urdf", R"(<robot name="x"><link name="a"/><link name="b"/><link name="c"/>)"
                   R"(<joint name="j1" type="fixed"><parent link="b"/><child link="c"/></joint>)"
                   R"(<joint name="j2" type="fixed"><parent link="c"/><child link="b"/></joint></robot>)"}},
       {"not a valid URDF", "the joints form a cycle"}},
      {"UrdfTwoRoots", Load::Urdf,
       {{"r.urdf", R"(<robot name="x"><link name="a"/><link name="b"/></robot>)"}}, {"not a valid URDF", "2 root links"}},
      {"UrdfJointWithoutParent", Load::Urdf,
       {{"r.urdf", R"(<robot name="x"><link name="a"/><link name="b"/><joint name="j" type="fixed"><child link="b"/></joint></robot>)"}},
       {"not a valid URDF", "j"}},
      {"UrdfUnknownJointType", Load::Urdf,
       {{"r.urdf", R"(<robot name="x"><link name="a"/><link name="b"/><joint name="j" type="hinge"><parent link="a"/><child link="b"/></joint></robot>)"}},
       {"not a valid URDF", "hinge"}},
      {"UrdfFloatingJoint", Load::Urdf,
       {{"r.urdf", R"(<robot name="x"><link name="a"/><link name="b"/><joint name="j" type="floating"><parent link="a"/><child link="b"/></joint></robot>)"}},
       {"joint 'j'", "expected revolute, continuous, prismatic or fixed"}},
      {"UrdfRevoluteWithoutLimit", Load::Urdf, {{"r.urdf", urdf("")}}, {"not a valid URDF", "limit"}},
      {"UrdfLimitsReversed", Load::Urdf,
       {{"r.urdf", urdf(R"(<limit lower="1" upper="-1" velocity="1" effort="1"/>)")}},
       {"joint 'j'", "<limit>", "expected lower <= upper"}},
      {"UrdfNaNLimit", Load::Urdf,
       {{"r.urdf", urdf(R"(<limit lower="nan" upper="1" velocity="1" effort="1"/>)")}},
       {"not a valid URDF", "lower value (nan) is not a valid float", "joint [j]"}},
      {"UrdfNegativeVelocity", Load::Urdf,
       {{"r.urdf", urdf(R"(<limit lower="-1" upper="1" velocity="-2" effort="1"/>)")}},
       {"joint 'j'", "<limit velocity>", "expected a velocity >= 0"}},
      {"UrdfZeroAxis", Load::Urdf,
       {{"r.urdf", urdf(R"(<limit lower="-1" upper="1" velocity="1" effort="1"/>)",
                        R"(<link name="b"/>)", R"(<axis xyz="0 0 0"/>)")}},
       {"joint 'j'", "<axis xyz>", "expected a finite direction"}},
      {"UrdfInfiniteOrigin", Load::Urdf,
       {{"r.urdf", urdf(R"(<limit lower="-1" upper="1" velocity="1" effort="1"/>)", R"(<link name="b"/>)",
                        R"(<axis xyz="0 0 1"/>)", R"(<origin xyz="inf 0 0"/>)")}},
       {"not a valid URDF", "[inf]", "joint [j]"}},
      {"UrdfNegativeSphere", Load::Urdf,
       {{"r.urdf", urdf(R"(<limit lower="-1" upper="1" velocity="1" effort="1"/>)",
                        R"(<link name="b"><collision><geometry><sphere radius="-0.05"/></geometry></collision></link>)")}},
       {"link 'b'", "<sphere radius>", "expected a finite radius > 0"}},
      {"UrdfZeroBox", Load::Urdf,
       {{"r.urdf", urdf(R"(<limit lower="-1" upper="1" velocity="1" effort="1"/>)",
                        R"(<link name="b"><collision><geometry><box size="0 0.1 0.1"/></geometry></collision></link>)")}},
       {"link 'b'", "<box size>", "expected three finite sizes > 0"}},
      {"UrdfMissingCollisionMesh", Load::Urdf,
       {{"r.urdf", urdf(R"(<limit lower="-1" upper="1" velocity="1" effort="1"/>)",
                        R"(<link name="b"><collision><geometry><mesh filename="package://p/nothing.stl"/></geometry></collision></link>)")}},
       {"link 'b'", "package://p/nothing.stl", "not found", "expected an existing OBJ or STL file"}},
      {"UrdfMissingFile", Load::Urdf, {{"", ""}}, {"URDF file not found", "expected a readable file"}},
      // --- meshes ------------------------------------------------------------------------
      {"ObjWithoutFaces", Load::Mesh, {{"m.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n"}},
       {"the mesh has no faces", "expected a triangle or polygon mesh"}},
      {"ObjEmpty", Load::Mesh, {{"m.obj", ""}}, {"the mesh has no faces"}},
      {"ObjIndexOutOfRange", Load::Mesh, {{"m.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"}}, {"m.obj"}},
      {"ObjInfiniteVertex", Load::Mesh, {{"m.obj", "v 0 0 0\nv 1e999 0 0\nv 0 1 0\nf 1 2 3\n"}},
       {"vertex 2", "expected finite coordinates"}},
      {"StlGarbage", Load::Mesh, {{"m.stl", "hello, this is not an STL file"}},
       {"not an STL file", "neither ASCII 'solid ...' nor a binary STL"}},
      {"StlAsciiWithoutFacets", Load::Mesh, {{"m.stl", "solid empty\nendsolid empty\n"}}, {"the mesh has no faces"}},
      {"StlAsciiShortVertex", Load::Mesh,
       {{"m.stl", "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0\nendloop\nendfacet\nendsolid\n"}},
       {"ASCII STL", "'vertex' without three numbers"}},
      {"StlAsciiTwoVertexFacet", Load::Mesh,
       {{"m.stl", "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\nendsolid\n"}},
       {"a facet with 2 vertices; expected 3"}},
      {"StlBinaryNaN", Load::Mesh, {{"m.stl", [] {
                                     std::string b(84 + 50, '\0');
                                     b[80] = 1;  // one triangle
                                     const float nan = std::numeric_limits<float>::quiet_NaN();
                                     std::memcpy(&b[84 + 12], &nan, 4);
                                     return b;
                                   }()}},
       {"vertex 1", "expected finite coordinates"}},
      {"UnknownMeshFormat", Load::Mesh, {{"m.ply", "ply\n"}}, {"unknown mesh format '.ply'", "expected .obj or .stl"}},
      {"MeshIsAFolder", Load::Mesh, {{"dir.obj/", ""}}, {"mesh file not found"}},
      {"StlBinaryWithoutTriangles", Load::Mesh, {{"m.stl", std::string(84, '\0')}}, {"the mesh has no faces"}},
      {"StlBinaryCountBeyondFile", Load::Mesh, {{"m.stl", [] {
                                     std::string b(84 + 50, '\0');
                                     b[82] = 1;  // 65536 triangles claimed, one present
                                     return b;
                                   }()}},
       {"not an STL file"}},
      {"ObstacleMeshWithoutFaces", Load::Scene,
       {{"s.json", scene(R"(, "obstacles": {"meshes": [{"mesh": "flat.obj"}]})")}, {"flat.obj", "v 0 0 0\nv 1 0 0\n"}},
       {"/obstacles/meshes/0/mesh", "flat.obj", "the mesh has no faces"}},
      // --- the scene file itself -----------------------------------------------------
      {"SceneMissingFile", Load::Scene, {{"", ""}}, {"scene file not found", "expected a readable JSON file"}},
      {"SceneIsAFolder", Load::Scene, {{"s.json/", ""}}, {"scene file not found"}},
      {"SceneBinaryGarbage", Load::Scene, {{"s.json", std::string("\xff\xfe\x00\x01{", 5)}},
       {"not valid JSON", "near `\\xff\\xfe\\x00\\x01{`", "expected a JSON object"}},
  };
}

class BadInput : public testing::TestWithParam<Case> {};

TEST_P(BadInput, NamesFileFieldAndExpectation) {
  const Case& c = GetParam();
  const decant::test::TempDir tmp(std::string("bad_input_") + c.name);
  const fs::path& dir = tmp.path();
  for (const File& f : c.files) {
    if (f.name.empty()) continue;
    if (f.name.back() == '/') {
      fs::create_directories(dir / f.name);
      continue;
    }
    std::ofstream(dir / f.name, std::ios::binary) << f.content;
  }
  const std::string first = c.files[0].name.empty() ? (c.load == Load::Scene ? "missing.json" : "missing.urdf") : c.files[0].name;
  const fs::path file = dir / (first.back() == '/' ? first.substr(0, first.size() - 1) : first);
  std::string message;
  try {
    switch (c.load) {
      case Load::Scene: io::load_scene(file); break;
      case Load::Urdf: io::load_urdf(file); break;
      case Load::Mesh: io::load_mesh(file); break;
    }
    ADD_FAILURE() << c.name << ": loaded without an error";
  } catch (const Error& e) {
    message = e.what();
  }
  EXPECT_NE(message.find(file.filename().string()), std::string::npos) << "the file is not named in:\n" << message;
  for (const std::string& s : c.expect) EXPECT_NE(message.find(s), std::string::npos) << "no '" << s << "' in:\n" << message;
}

INSTANTIATE_TEST_SUITE_P(Table, BadInput, testing::ValuesIn(cases()),
                         [](const testing::TestParamInfo<Case>& i) { return std::string(i.param.name); });

// Unreadable files (the issue's "missing or unreadable"): a scene, a URDF, an OBJ and an
// STL that exist but cannot be opened (mode 000) are refused naming the file, the reason
// and what was expected. Root reads a file whatever its mode, and CI runs as root, so the
// loads run with the filesystem uid of nobody (setfsuid: this thread only; the kernel
// drops CAP_DAC_OVERRIDE with it and gives it back when fsuid returns to 0).
TEST(BadInputUnreadable, NamesFileReasonAndExpectation) {
  const decant::test::TempDir tmp("unreadable");
  const fs::path& dir = tmp.path();
  struct Item {
    Load load;
    const char* name;
    std::string content;
    std::vector<std::string> expect;
  };
  const std::vector<Item> items = {
      {Load::Scene, "s.json", scene(), {"cannot read the scene file (Permission denied)", "expected a readable JSON file"}},
      {Load::Urdf, "r.urdf", urdf(), {"cannot read the URDF file (Permission denied)", "expected a readable file"}},
      {Load::Mesh, "m.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
       {"cannot read the mesh file (Permission denied)", "expected a readable .obj or .stl file"}},
      {Load::Mesh, "m.stl", "solid x\nendsolid x\n", {"cannot read the mesh file (Permission denied)"}},
  };
  for (const Item& it : items) {
    const fs::path file = dir / it.name;
    std::ofstream(file) << it.content;
    ASSERT_EQ(::chmod(file.c_str(), 0), 0);
  }
  const bool root = ::geteuid() == 0;
  if (root) ::setfsuid(65534);
  std::vector<std::string> messages;
  bool readable = false;
  for (const Item& it : items) {
    const fs::path file = dir / it.name;
    readable = readable || std::ifstream(file).is_open();
    std::string message;
    try {
      switch (it.load) {
        case Load::Scene: io::load_scene(file); break;
        case Load::Urdf: io::load_urdf(file); break;
        case Load::Mesh: io::load_mesh(file); break;
      }
    } catch (const Error& e) {
      message = e.what();
    }
    messages.push_back(message);
  }
  if (root) ::setfsuid(0);
  if (readable) GTEST_SKIP() << "mode-000 files stay readable here (no CAP_SETUID to drop the filesystem uid?)";
  for (std::size_t i = 0; i < items.size(); ++i) {
    EXPECT_NE(messages[i].find(items[i].name), std::string::npos) << "the file is not named in:\n" << messages[i];
    for (const std::string& e : items[i].expect)
      EXPECT_NE(messages[i].find(e), std::string::npos) << "no '" << e << "' in:\n" << messages[i];
  }
}

// Particle counts beyond memory: refused with the estimate, naming the field that sets the
// count (io/memory_budget.h). 1e-5 m spacing in half a 0.28 m bottle is ~1e11 particles.
TEST(MemoryBudget, FineSpacingIsRefusedWithTheEstimate) {
  const decant::test::TempDir tmp("budget");
  const fs::path& dir = tmp.path();
  const fs::path f = dir / "fine.json";
  std::ofstream(f) << scene(R"(, "liquid": {"particle_spacing": 0.00001})");
  io::SceneOptions quick;
  quick.analyse_containers = false;
  const io::Scene s = io::load_scene(f, quick);
  const io::MemoryEstimate e = io::estimate_memory(s, true);
  // Unanalysed: the bottle's bounding box (0.08 × 0.08 × 0.28 m) bounds the cavity: 1.8e-3 m³
  // / (1e-5 m)³ = 1.8e12 particles — within 5% of that (the one-spacing padding).
  EXPECT_NEAR(e.particles, 1.8e12, 0.05 * 1.8e12);
  try {
    io::check_memory_budget(s, e, 8e9, "--memory-budget 8G");
    FAIL() << "expected an error";
  } catch (const Error& err) {
    const std::string m = err.what();
    EXPECT_NE(m.find("fine.json"), std::string::npos) << m;
    EXPECT_NE(m.find("/liquid/particle_spacing"), std::string::npos) << m;
    EXPECT_NE(m.find("particles: engine"), std::string::npos) << m;
    EXPECT_NE(m.find("expected at most the memory budget of 8.00 GB"), std::string::npos) << m;
  }
}

// The default scene of a test fits: the estimate is what the engine figures say. The
// small_pour scene's ~700 particles need ~1.5 MB (2.1 kB each with the analysis).
TEST(MemoryBudget, CountFieldAndBudgetParsing) {
  EXPECT_DOUBLE_EQ(io::parse_memory_budget("8G", "x"), 8e9);
  EXPECT_DOUBLE_EQ(io::parse_memory_budget("500M", "x"), 5e8);
  EXPECT_DOUBLE_EQ(io::parse_memory_budget("2GiB", "x"), 2.0 * 1024 * 1024 * 1024);
  EXPECT_DOUBLE_EQ(io::parse_memory_budget("1000", "x"), 1000);
  EXPECT_NEAR(io::parse_memory_budget("50%", "x"), io::default_memory_budget_bytes(), 1);
  for (const char* bad : {"", "-1G", "lots", "5X", "nan", "0"}) {
    try {
      io::parse_memory_budget(bad, "--memory-budget");
      ADD_FAILURE() << bad << " accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("--memory-budget: found '"), std::string::npos) << e.what();
    }
  }
  io::Scene s;
  s.file = "count.json";
  s.liquid.particle_count = 1'000'000;
  s.liquid.boxes.push_back({"b", Eigen::Vector3d(0.1, 0.1, 0.1), Eigen::Isometry3d::Identity()});
  const io::MemoryEstimate e = io::estimate_memory(s, false);
  EXPECT_EQ(e.particles, 1e6);
  EXPECT_EQ(e.driver, "/liquid/particle_count");
  // 300 B engine + 5 frames × 28 B, no analysis: 440 MB for 1e6 particles (plus no solids).
  EXPECT_NEAR(e.total_bytes(), 440e6, 1e6);
}

}  // namespace
