// `decant scene`, `decant container`, `decant robot` through the executable.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "run_decant.h"
#include "tests/temp_dir.h"

using decant::test::DecantRun;
using decant::test::run_decant;

namespace {const std::string kData = DECANT_TEST_DATA_DIR;
}  // namespace

TEST(SceneCli, BadSceneListsEveryProblemAndExits1) {
  const decant::test::TempDir tmp("scene_cli");
  const auto f = tmp / "decant_cli_bad_scene.json";
  std::ofstream(f) << R"({"liquid": {"viscosity": "thick", "boxes": [{"size": [0.1, 0.1, 0.1]}]},
                          "time": {"dt": -0.01}})";
  const auto r = run_decant("scene " + f.string());
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("/liquid/viscosity"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("/time/dt"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("decant_cli_bad_scene.json"), std::string::npos) << r.out;
}

TEST(SceneCli, BundledSceneValidates) {
  const auto r = run_decant("--quiet scene --no-analysis " + std::string(DECANT_SOURCE_DIR) +
                            "/bench/scenes/iiwa_bottle_glass.json");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("\"end_effector\": \"iiwa_link_7\""), std::string::npos) << r.out;
}

TEST(SceneCli, ContainerAndRobotPrintJson) {
  auto r = run_decant("--quiet container " + kData + "/containers/pyrobolearn/ikea_glass.obj");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("\"opening_centre\""), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"cavity_volume\""), std::string::npos) << r.out;
  r = run_decant("--quiet robot " + kData + "/robots/iiwa14-drake/iiwa14_spheres_collision.urdf --tip iiwa_link_7 "
                 "--fk 0,0,0,0,0,0,0 --link iiwa_link_7");
  EXPECT_EQ(r.code, 0) << r.out;
  // At q = 0 the iiwa14 is straight up: link 7 at z = 0.1575+0.2025+0.2045+0.2155+0.1845+0.2155+0.081 = 1.261 m.
  EXPECT_NE(r.out.find("\"position\""), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("1.261"), std::string::npos) << r.out;
  r = run_decant("--quiet robot " + kData + "/robots/iiwa14-drake/iiwa14_spheres_collision.urdf --fk 1,2");
  EXPECT_EQ(r.code, 1) << r.out;
}
