// URDF loading of the three real robots; forward kinematics against an independent
// product of the URDF joint origins (read straight from urdfdom), Jacobians against
// central finite differences.
#include "io/urdf_loader.h"

#include <gtest/gtest.h>
#include <urdf_model/model.h>
#include <urdf_parser/urdf_parser.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>

#include "io/mesh_loader.h"
#include "planner/collision_spheres.h"

#include "kernels/error.h"
#include "tests/temp_dir.h"

namespace fs = std::filesystem;
using namespace decant;

namespace {

const fs::path kRobots = fs::path(DECANT_TEST_DATA_DIR) / "robots";

struct RobotCase {
  const char* urdf;
  const char* tip;
  int dofs;
};
const RobotCase kCases[] = {
    {"iiwa14-drake/iiwa14_spheres_collision.urdf", "iiwa_link_ee", 7},
    {"kuka_iiwa-bullet3/model.urdf", "lbr_iiwa_link_7", 7},
    {"franka_panda-bullet3/panda.urdf", "panda_grasptarget", 7},
};

// 4x4 homogeneous matrix of a urdf::Pose, written out from the quaternion by hand
// (independent of Eigen's quaternion conversion and of the loader).
Eigen::Matrix4d pose_matrix(const urdf::Pose& p) {
  const double w = p.rotation.w, x = p.rotation.x, y = p.rotation.y, z = p.rotation.z;
  const double n = std::sqrt(w * w + x * x + y * y + z * z);
  const double a = w / n, b = x / n, c = y / n, d = z / n;
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T << a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c), p.position.x,
      2 * (b * c + a * d), a * a - b * b + c * c - d * d, 2 * (c * d - a * b), p.position.y,
      2 * (b * d - a * c), 2 * (c * d + a * b), a * a - b * b - c * c + d * d, p.position.z,
      0, 0, 0, 1;
  return T;
}

// Rodrigues' formula for a rotation by t about unit axis k.
Eigen::Matrix4d joint_matrix(const urdf::Joint& j, double t) {
  Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  Eigen::Vector3d k(j.axis.x, j.axis.y, j.axis.z);
  if (j.type == urdf::Joint::REVOLUTE || j.type == urdf::Joint::CONTINUOUS) {
    k.normalize();
    Eigen::Matrix3d K;
    K << 0, -k.z(), k.y(), k.z(), 0, -k.x(), -k.y(), k.x(), 0;
    M.block<3, 3>(0, 0) = Eigen::Matrix3d::Identity() + std::sin(t) * K + (1 - std::cos(t)) * K * K;
  } else if (j.type == urdf::Joint::PRISMATIC) {
    M.block<3, 1>(0, 3) = t * k.normalized();
  }
  return M;
}

// world <- link as the product of origin * motion from the root down to `link`.
Eigen::Matrix4d reference_fk(const urdf::ModelInterface& urdf, const planner::RobotModel& model,
                             const std::string& link, const Eigen::VectorXd& q) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  for (urdf::LinkConstSharedPtr l = urdf.getLink(link); l && l->parent_joint;
       l = urdf.getLink(l->parent_joint->parent_link_name)) {
    const urdf::Joint& j = *l->parent_joint;
    const int dof = model.joints[model.joint_index(j.name)].dof;
    const double t = dof >= 0 ? q[dof] : 0.0;
    T = pose_matrix(j.parent_to_joint_origin_transform) * joint_matrix(j, t) * T;
  }
  return T;
}

io::UrdfOptions tip(const char* link) {
  io::UrdfOptions o;
  o.tip_link = link;
  return o;
}

Eigen::VectorXd random_q(const planner::RobotModel& m, std::mt19937& rng) {
  Eigen::VectorXd q(m.dofs());
  for (int d = 0; d < m.dofs(); ++d) {
    const double lo = std::isfinite(m.lower_limits()[d]) ? m.lower_limits()[d] : -M_PI;
    const double hi = std::isfinite(m.upper_limits()[d]) ? m.upper_limits()[d] : M_PI;
    q[d] = std::uniform_real_distribution<double>(lo, hi)(rng);
  }
  return q;
}

}  // namespace

TEST(UrdfLoader, AllThreeRobotsLoadWithJointsAndLimits) {
  for (const RobotCase& c : kCases) {
    std::vector<std::string> warnings;
    auto m = io::load_urdf(kRobots / c.urdf, tip(c.tip), &warnings);
    EXPECT_EQ(m.dofs(), c.dofs) << c.urdf;
    for (int d = 0; d < m.dofs(); ++d) {
      EXPECT_TRUE(std::isfinite(m.lower_limits()[d])) << c.urdf;
      EXPECT_LT(m.lower_limits()[d], m.upper_limits()[d]) << c.urdf;
      EXPECT_GT(m.velocity_limits()[d], 0.0) << c.urdf;
    }
    // Every collision mesh resolved to an existing file.
    for (const auto& l : m.links) {
      for (const auto& s : l.collision) {
        if (s.kind == planner::CollisionShape::Kind::Mesh) {
          EXPECT_TRUE(fs::exists(s.mesh_path)) << c.urdf << " " << l.name;
        }
      }
    }
  }
}

TEST(UrdfLoader, Iiwa14LimitsAndSpheresAsInTheFile) {
  auto m = io::load_urdf(kRobots / "iiwa14-drake/iiwa14_spheres_collision.urdf");
  EXPECT_EQ(m.dofs(), 7);  // default tip: a leaf below all seven revolute joints
  EXPECT_DOUBLE_EQ(m.lower_limits()[0], -2.96705972839);
  EXPECT_DOUBLE_EQ(m.velocity_limits()[0], 1.4835298641951802);
  EXPECT_DOUBLE_EQ(m.velocity_limits()[6], 2.356194490192345);
  const auto& l1 = m.links[m.link_index("iiwa_link_1")];
  ASSERT_EQ(l1.collision.size(), 1u);
  EXPECT_EQ(l1.collision[0].kind, planner::CollisionShape::Kind::Sphere);
  EXPECT_DOUBLE_EQ(l1.collision[0].size.x(), 0.07959901601);
}

TEST(UrdfLoader, MissingVisualMeshWarnsMissingCollisionMeshFails) {
  std::vector<std::string> warnings;
  io::load_urdf(kRobots / "franka_panda-bullet3/panda.urdf", {}, &warnings);
  ASSERT_FALSE(warnings.empty());  // its visual meshes are not shipped
  EXPECT_NE(warnings[0].find("visual mesh"), std::string::npos) << warnings[0];

  const decant::test::TempDir tmp("urdf_test");
  const fs::path& dir = tmp.path();
  std::ofstream(dir / "bad.urdf") << R"(<robot name="r"><link name="a"/>
    <link name="b"><collision><geometry><mesh filename="package://nowhere/gone.stl"/></geometry></collision></link>
    <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1" effort="1"/></joint></robot>)";
  try {
    io::load_urdf(dir / "bad.urdf");
    FAIL() << "no throw";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("bad.urdf"), std::string::npos) << msg;
    EXPECT_NE(msg.find("link 'b'"), std::string::npos) << msg;
    EXPECT_NE(msg.find("package://nowhere/gone.stl"), std::string::npos) << msg;
  }
  EXPECT_THROW(io::load_urdf(dir / "missing.urdf"), Error);
  EXPECT_THROW(io::load_urdf(kRobots / "iiwa14-drake/iiwa14_spheres_collision.urdf",
                             tip("no_such_link")),
               Error);
}

TEST(UrdfLoader, PackageUriResolvesThroughSearchPaths) {
  const decant::test::TempDir tmp("urdf_pkg");
  const fs::path& dir = tmp.path();
  fs::create_directories(dir / "pkgroot" / "mypkg" / "m");
  std::ofstream(dir / "pkgroot" / "mypkg" / "m" / "x.stl") << "solid x\nendsolid x\n";
  auto r = io::resolve_mesh_uri("package://mypkg/m/x.stl", dir / "elsewhere", {dir / "pkgroot"});
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->filename(), "x.stl");
  EXPECT_FALSE(io::resolve_mesh_uri("package://mypkg/m/x.stl", dir / "elsewhere", {}).has_value());
}

// FK vs the independent product, for every link of every robot at 20 random
// configurations. Tolerance 1e-9 (the issue's): both are ~10 products of O(1) matrices,
// so the true difference is ~1e-15.
TEST(UrdfLoader, ForwardKinematicsMatchesProductOfJointOrigins) {
  std::mt19937 rng(5);
  for (const RobotCase& c : kCases) {
    auto m = io::load_urdf(kRobots / c.urdf, tip(c.tip));
    auto urdf = urdf::parseURDFFile((kRobots / c.urdf).string());
    ASSERT_TRUE(urdf);
    planner::RobotData d(m);
    for (int trial = 0; trial < 20; ++trial) {
      const Eigen::VectorXd q = random_q(m, rng);
      planner::forward_kinematics(m, d, q);
      for (std::size_t l = 0; l < m.links.size(); ++l) {
        const Eigen::Matrix4d want = reference_fk(*urdf, m, m.links[l].name, q);
        const double err = (d.link_pose[l].matrix() - want).cwiseAbs().maxCoeff();
        EXPECT_LT(err, 1e-9) << c.urdf << " link " << m.links[l].name;
      }
    }
  }
}

// Jacobians vs central differences with h = 1e-6 (truncation ~h² ≈ 1e-12 m, roundoff
// ~1e-16/h ≈ 1e-10): the issue's 1e-6 has a wide margin.
TEST(UrdfLoader, JacobiansMatchCentralDifferencesOnAllRobots) {
  std::mt19937 rng(7);
  const double h = 1e-6;
  for (const RobotCase& c : kCases) {
    auto m = io::load_urdf(kRobots / c.urdf, tip(c.tip));
    m.base_pose.translation() = Eigen::Vector3d(0.1, -0.2, 0.3);
    m.base_pose.linear() = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    planner::RobotData d(m), dp(m), dm(m);
    const int D = m.dofs();
    Eigen::Matrix3Xd J(3, D), W(3, D);
    for (int trial = 0; trial < 5; ++trial) {
      const Eigen::VectorXd q = random_q(m, rng);
      planner::forward_kinematics(m, d, q);
      for (std::size_t l = 0; l < m.links.size(); ++l) {
        const Eigen::Vector3d local(0.03, -0.05, 0.07);
        const Eigen::Vector3d p = d.link_pose[l] * local;
        planner::point_jacobian(m, d, static_cast<int>(l), p, J);
        planner::angular_jacobian(m, d, static_cast<int>(l), W);
        for (int k = 0; k < D; ++k) {
          Eigen::VectorXd e = Eigen::VectorXd::Zero(D);
          e[k] = h;
          planner::forward_kinematics(m, dp, q + e);
          planner::forward_kinematics(m, dm, q - e);
          const Eigen::Vector3d fd = (dp.link_pose[l] * local - dm.link_pose[l] * local) / (2 * h);
          EXPECT_LT((fd - J.col(k)).norm(), 1e-6) << c.urdf << " " << m.links[l].name << " dof " << k;
          const Eigen::Matrix3d dR = (dp.link_pose[l].linear() - dm.link_pose[l].linear()) / (2 * h);
          for (int col = 0; col < 3; ++col)
            EXPECT_LT((dR.col(col) - W.col(k).cross(d.link_pose[l].linear().col(col))).norm(), 1e-6)
                << c.urdf << " " << m.links[l].name << " dof " << k;
        }
      }
    }
  }
}

// Fitted spheres cover every sampled surface point of each link's collision geometry
// (tolerance 0: the fitter adds its sampling spacing to each radius); URDF spheres are
// kept as they are; at most max_per_link spheres per link.
TEST(UrdfLoader, FittedSpheresCoverEveryLinkOfTheRealRobots) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> U(0, 1);
  for (const RobotCase& c : kCases) {
    auto m = io::load_urdf(kRobots / c.urdf, tip(c.tip));
    std::vector<std::string> report;
    const auto set = planner::robot_spheres(m, 12, io::load_mesh_surface, &report);
    for (const auto& line : report) std::cout << c.urdf << ": " << line << "\n";
    for (int l = 0; l < static_cast<int>(m.links.size()); ++l) {
      std::vector<const planner::CollisionSphere*> mine;
      for (const auto& s : set.spheres)
        if (s.link == l) mine.push_back(&s);
      if (!m.links[l].collision.empty()) {
        EXPECT_FALSE(mine.empty()) << m.links[l].name;
      }
      EXPECT_LE(mine.size(), 12u) << m.links[l].name;
      for (const auto& shape : m.links[l].collision) {
        if (shape.kind == planner::CollisionShape::Kind::Sphere) continue;
        const auto mesh = planner::shape_mesh(shape, io::load_mesh_surface);
        double worst = -1;
        for (int i = 0; i < 3000; ++i) {
          const auto& t = mesh.triangles[std::min<std::size_t>(mesh.triangles.size() - 1,
                                                               static_cast<std::size_t>(U(rng) * mesh.triangles.size()))];
          double u = U(rng), v = U(rng);
          if (u + v > 1) u = 1 - u, v = 1 - v;
          const Eigen::Vector3d p = mesh.vertices[t[0]] + u * (mesh.vertices[t[1]] - mesh.vertices[t[0]]) +
                                    v * (mesh.vertices[t[2]] - mesh.vertices[t[0]]);
          double best = 1e9;
          for (const auto* s : mine) best = std::min(best, (p - s->centre).norm() - s->radius);
          worst = std::max(worst, best);
        }
        EXPECT_LE(worst, 0.0) << c.urdf << " " << m.links[l].name;
      }
    }
  }
}
