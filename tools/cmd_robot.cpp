// `decant robot URDF [--fk q1,…,qD --link NAME] [--spheres]`: the robot's joints and limits,
// a link's pose at a configuration and the collision spheres, as JSON on stdout.
#include <nlohmann/json.hpp>

#include <cmath>
#include <iostream>
#include <sstream>

#include "io/mesh_loader.h"
#include "io/urdf_loader.h"
#include "kernels/error.h"
#include "planner/collision_spheres.h"
#include "planner/robot_model.h"
#include "tools/cli.h"

namespace decant::cli {

namespace {

struct RobotArgs {
  std::string urdf, fk, link, tip;
  std::vector<std::string> package_paths;
  bool spheres = false;
  int max_spheres = 12;
};

const char* type_name(planner::JointType t) {
  switch (t) {
    case planner::JointType::Revolute: return "revolute";
    case planner::JointType::Continuous: return "continuous";
    case planner::JointType::Prismatic: return "prismatic";
    case planner::JointType::Fixed: return "fixed";
  }
  return "?";
}

nlohmann::json limit(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

int run_robot(const RobotArgs& a) {
  io::UrdfOptions uo;
  uo.tip_link = a.tip;
  for (const auto& p : a.package_paths) uo.package_paths.emplace_back(p);
  std::vector<std::string> warnings;
  planner::RobotModel m = io::load_urdf(a.urdf, uo, &warnings);
  nlohmann::json j;
  j["name"] = m.name;
  j["root"] = m.links[0].name;
  j["tip"] = m.links[m.tip_link].name;
  j["dofs"] = m.dofs();
  j["joints"] = nlohmann::json::array();
  for (const auto& jt : m.joints)
    j["joints"].push_back({{"name", jt.name}, {"type", type_name(jt.type)},
                           {"parent", m.links[jt.parent_link].name}, {"child", m.links[jt.child_link].name},
                           {"dof", jt.dof}, {"lower", limit(jt.lower)}, {"upper", limit(jt.upper)},
                           {"velocity", limit(jt.velocity)}});
  j["warnings"] = warnings.size();
  if (!a.fk.empty()) {
    Eigen::VectorXd q(m.dofs());
    std::stringstream ss(a.fk);
    std::string item;
    int n = 0;
    while (std::getline(ss, item, ',')) {
      try {
        if (n < m.dofs()) q[n] = std::stod(item);
      } catch (const std::exception&) {
        fail("--fk: '", item, "' is not a number; expected ", m.dofs(), " comma-separated joint positions");
      }
      ++n;
    }
    if (n != m.dofs())
      fail("--fk: ", n, " values; expected ", m.dofs(), " (joints ", nlohmann::json(m.dof_names()).dump(), ")");
    planner::RobotData d(m);
    planner::forward_kinematics(m, d, q);
    const int l = a.link.empty() ? m.tip_link : m.link_index(a.link);
    const Eigen::Isometry3d& T = d.link_pose[l];
    nlohmann::json M = nlohmann::json::array();
    for (int r = 0; r < 4; ++r) M.push_back({T.matrix()(r, 0), T.matrix()(r, 1), T.matrix()(r, 2), T.matrix()(r, 3)});
    const Eigen::Quaterniond qu(T.linear());
    j["fk"] = {{"link", m.links[l].name},
               {"q", std::vector<double>(q.data(), q.data() + q.size())},
               {"position", {T.translation().x(), T.translation().y(), T.translation().z()}},
               {"quaternion_wxyz", {qu.w(), qu.x(), qu.y(), qu.z()}},
               {"matrix", M}};
  }
  if (a.spheres) {
    std::vector<std::string> report;
    planner::SphereSet set = planner::robot_spheres(m, a.max_spheres, io::load_mesh_surface, &report);
    planner::build_self_collision_pairs(m, set);
    nlohmann::json sj = nlohmann::json::array();
    for (const auto& s : set.spheres)
      sj.push_back({{"link", m.links[s.link].name}, {"centre", {s.centre.x(), s.centre.y(), s.centre.z()}},
                    {"radius", s.radius}});
    j["spheres"] = sj;
    j["sphere_report"] = report;
    j["self_pairs"] = set.self_pairs.size();
  }
  std::cout << j.dump(2) << std::endl;
  return kExitOk;
}

}  // namespace

void add_robot_command(Cli& cli) {
  auto a = std::make_shared<RobotArgs>();
  CLI::App* sub = cli.add("robot", "Print a URDF robot's joints, limits, a link pose (--fk) and spheres as JSON",
                          [a] { return run_robot(*a); });
  sub->add_option("URDF", a->urdf, "The URDF file")->required()->check(CLI::ExistingFile);
  sub->add_option("--fk", a->fk, "Joint positions q1,...,qD (rad or m): print the pose of --link");
  sub->add_option("--link", a->link, "Link whose pose --fk prints (default: the tip)");
  sub->add_option("--tip", a->tip, "End of the planning chain (default: the deepest revolute chain)");
  sub->add_option("--package-path", a->package_paths, "Folder searched for package:// URIs (repeatable)");
  sub->add_flag("--spheres", a->spheres, "Print the collision spheres (URDF spheres; others fitted)");
  sub->add_option("--max-spheres", a->max_spheres, "Fitted spheres per link at most")->check(CLI::Range(1, 256));
}

}  // namespace decant::cli
