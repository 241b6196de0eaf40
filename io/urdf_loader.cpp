// URDF -> RobotModel (see urdf_loader.h).
#include "io/urdf_loader.h"

#include <console_bridge/console.h>
#include <tinyxml.h>
#include <spdlog/spdlog.h>
#include <urdf_model/model.h>
#include <urdf_parser/urdf_parser.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <deque>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>

#include "kernels/error.h"

namespace decant::io {

namespace fs = std::filesystem;
using planner::CollisionShape;
using planner::JointType;

namespace {

Eigen::Isometry3d to_isometry(const urdf::Pose& p) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = Eigen::Quaterniond(p.rotation.w, p.rotation.x, p.rotation.y, p.rotation.z)
                   .normalized()
                   .toRotationMatrix();
  t.translation() = Eigen::Vector3d(p.position.x, p.position.y, p.position.z);
  return t;
}

bool exists_file(const fs::path& p) {
  std::error_code ec;
  return fs::is_regular_file(p, ec);
}

bool finite(const urdf::Vector3& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }
bool finite(const urdf::Pose& p) {
  return finite(p.position) && std::isfinite(p.rotation.x) && std::isfinite(p.rotation.y) &&
         std::isfinite(p.rotation.z) && std::isfinite(p.rotation.w);
}

// urdfdom reports why a file is not a URDF only through console_bridge's process-wide
// output handler (to stderr). While parsing, its errors are collected here instead so that
// the Error names the reason (issue 10: "one clear error: file, field, expectation").
// console_bridge's handler is global: parses are serialized by a mutex.
class CaptureErrors : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_ERROR) errors += (errors.empty() ? "" : "; ") + text;
  }
  std::string errors;
};

// The tree check urdfdom makes only after building its link graph, made first: urdfdom's
// failure path there leaks the half-built graph (shared_ptr cycles; found by
// bench/fuzz/fuzz_urdf: "parent link [..] of joint [..] not found"), which matters in a
// long-lived process (the C API). Returns the first problem, or "" for urdfdom to parse.
std::string tree_problem(const std::string& xml) {
  TiXmlDocument doc;
  doc.Parse(xml.c_str());
  if (doc.Error())
    return "XML error at line " + std::to_string(doc.ErrorRow()) + ", column " + std::to_string(doc.ErrorCol()) +
           ": " + doc.ErrorDesc();
  const TiXmlElement* robot = doc.FirstChildElement("robot");
  if (!robot) return "no <robot> element";
  std::map<std::string, int> links;  // name -> parents
  std::multimap<std::string, std::string> children;
  for (const TiXmlElement* l = robot->FirstChildElement("link"); l; l = l->NextSiblingElement("link")) {
    const char* name = l->Attribute("name");
    if (!name) return "a <link> without a name";
    if (!links.emplace(name, 0).second) return "link '" + std::string(name) + "' defined twice";
  }
  if (links.empty()) return "no <link> elements";
  for (const TiXmlElement* j = robot->FirstChildElement("joint"); j; j = j->NextSiblingElement("joint")) {
    const char* jn = j->Attribute("name");
    const std::string name = jn ? jn : "?";
    const TiXmlElement* parent = j->FirstChildElement("parent");
    const TiXmlElement* child = j->FirstChildElement("child");
    const char* pl = parent ? parent->Attribute("link") : nullptr;
    const char* cl = child ? child->Attribute("link") : nullptr;
    if (!pl || !cl) return "joint [" + name + "] is missing <parent link=...> or <child link=...>";
    if (!links.count(pl)) return "joint [" + name + "]: parent link [" + pl + "] is not a <link> of the robot";
    if (!links.count(cl)) return "joint [" + name + "]: child link [" + cl + "] is not a <link> of the robot";
    if (std::string(pl) == cl) return "joint [" + name + "]: link [" + pl + "] is its own parent";
    if (++links[cl] > 1) return "link [" + std::string(cl) + "] has more than one parent joint";
    children.emplace(pl, cl);
  }
  std::string root;
  int roots = 0;
  for (const auto& [n, parents] : links)
    if (parents == 0) {
      ++roots;
      root = n;
    }
  if (roots != 1) return std::to_string(roots) + " root links (links without a parent joint); expected 1";
  std::size_t reached = 0;  // every link below the root: no cycle apart from it
  for (std::deque<std::string> q{root}; !q.empty(); q.pop_front(), ++reached) {
    auto [b, e] = children.equal_range(q.front());
    for (auto it = b; it != e; ++it) q.push_back(it->second);
    if (reached > links.size()) break;
  }
  if (reached != links.size()) return "the joints form a cycle (not every link hangs below the root link)";
  return "";
}

urdf::ModelInterfaceSharedPtr parse_urdf_text(const std::string& xml, std::string& errors) {
  errors = tree_problem(xml);
  if (!errors.empty()) return nullptr;
  static std::mutex m;
  std::lock_guard lock(m);
  CaptureErrors capture;
  console_bridge::useOutputHandler(&capture);
  urdf::ModelInterfaceSharedPtr model;
  try {
    model = urdf::parseURDF(xml);
  } catch (...) {
    console_bridge::restorePreviousOutputHandler();
    throw;
  }
  console_bridge::restorePreviousOutputHandler();
  errors = capture.errors;
  return model;
}

}  // namespace

std::optional<fs::path> resolve_mesh_uri(std::string_view uri, const fs::path& urdf_dir,
                                         const std::vector<fs::path>& package_paths) {
  constexpr std::string_view kPackage = "package://";
  constexpr std::string_view kFile = "file://";
  std::vector<fs::path> candidates;
  if (uri.starts_with(kPackage)) {
    const std::string rest_all(uri.substr(kPackage.size()));
    const auto slash = rest_all.find('/');
    const std::string pkg = slash == std::string::npos ? rest_all : rest_all.substr(0, slash);
    const std::string rest = slash == std::string::npos ? std::string() : rest_all.substr(slash + 1);
    for (const fs::path& s : package_paths) {
      candidates.push_back(s / pkg / rest);
      candidates.push_back(s / rest);
    }
    for (fs::path d = urdf_dir; !d.empty(); d = d.parent_path()) {
      candidates.push_back(d / pkg / rest);
      candidates.push_back(d / rest);
      if (d == d.parent_path()) break;
    }
  } else if (uri.starts_with(kFile)) {
    candidates.emplace_back(std::string(uri.substr(kFile.size())));
  } else {
    const fs::path p{std::string(uri)};
    candidates.push_back(p.is_absolute() ? p : urdf_dir / p);
  }
  for (const fs::path& c : candidates)
    if (exists_file(c)) return fs::weakly_canonical(c);
  return std::nullopt;
}

planner::RobotModel load_urdf(const fs::path& file, const UrdfOptions& options,
                              std::vector<std::string>* warnings) {
  if (!exists_file(file)) fail(file.string(), ": URDF file not found (expected a readable file)");
  errno = 0;
  std::ifstream in(file);
  if (!in)  // exists but cannot be opened: permissions (tests/io/bad_input_test.cpp, Unreadable)
    fail(file.string(), ": cannot read the URDF file (", errno ? std::strerror(errno) : "open failed",
         "); expected a readable file");
  std::stringstream ss;
  ss << in.rdbuf();
  if (!in && !in.eof()) fail(file.string(), ": cannot read the URDF file; expected a readable file");
  urdf::ModelInterfaceSharedPtr urdf;
  std::string errors;
  try {
    urdf = parse_urdf_text(ss.str(), errors);
  } catch (const std::exception& e) {
    fail(file.string(), ": not a valid URDF (urdfdom: ", e.what(), "); expected a <robot> with <link> and <joint> elements");
  }
  if (!urdf)
    fail(file.string(), ": not a valid URDF (urdfdom: ", errors.empty() ? "no reason given" : errors,
         "); expected well-formed XML: one <robot name=...> with <link>s and <joint>s forming a tree");
  const fs::path dir = fs::absolute(file).parent_path();

  int missing_visuals = 0;
  planner::RobotModel model;
  model.name = urdf->getName();
  urdf::LinkConstSharedPtr root = urdf->getRoot();
  if (!root) fail(file.string(), ": the URDF has no root link");

  // Breadth-first from the root: links[0] is the root, joints in topological order.
  std::map<std::string, int> link_of;
  std::deque<urdf::LinkConstSharedPtr> queue{root};
  auto add_link = [&](const urdf::LinkConstSharedPtr& l, int parent_joint) {
    planner::Link link;
    link.name = l->name;
    link.parent_joint = parent_joint;
    for (const urdf::CollisionSharedPtr& c : l->collision_array) {
      if (!c || !c->geometry) continue;
      CollisionShape s;
      if (!finite(c->origin))
        fail(file.string(), ": link '", l->name, "': <collision><origin>: not finite; expected finite xyz and rpy");
      s.origin = to_isometry(c->origin);
      switch (c->geometry->type) {
        case urdf::Geometry::SPHERE: {
          s.kind = CollisionShape::Kind::Sphere;
          s.size = {std::static_pointer_cast<urdf::Sphere>(c->geometry)->radius, 0, 0};
          if (!(s.size.x() > 0) || !std::isfinite(s.size.x()))
            fail(file.string(), ": link '", l->name, "': <collision><sphere radius>: found ", s.size.x(),
                 "; expected a finite radius > 0 (m)");
          break;
        }
        case urdf::Geometry::BOX: {
          auto b = std::static_pointer_cast<urdf::Box>(c->geometry);
          s.kind = CollisionShape::Kind::Box;
          s.size = {b->dim.x, b->dim.y, b->dim.z};
          if (!((s.size.array() > 0).all() && s.size.allFinite()))
            fail(file.string(), ": link '", l->name, "': <collision><box size>: found (", s.size.transpose(),
                 "); expected three finite sizes > 0 (m)");
          break;
        }
        case urdf::Geometry::CYLINDER: {
          auto cy = std::static_pointer_cast<urdf::Cylinder>(c->geometry);
          s.kind = CollisionShape::Kind::Cylinder;
          s.size = {cy->radius, cy->length, 0};
          if (!(cy->radius > 0 && cy->length > 0 && std::isfinite(cy->radius) && std::isfinite(cy->length)))
            fail(file.string(), ": link '", l->name, "': <collision><cylinder>: found radius ", cy->radius,
                 ", length ", cy->length, "; expected a finite radius and length > 0 (m)");
          break;
        }
        case urdf::Geometry::MESH: {
          auto m = std::static_pointer_cast<urdf::Mesh>(c->geometry);
          s.kind = CollisionShape::Kind::Mesh;
          s.size = {m->scale.x, m->scale.y, m->scale.z};
          if (!((s.size.array() > 0).all() && s.size.allFinite()))
            fail(file.string(), ": link '", l->name, "': <collision><mesh scale>: found (", s.size.transpose(),
                 "); expected three finite factors > 0");
          auto resolved = resolve_mesh_uri(m->filename, dir, options.package_paths);
          if (!resolved)
            fail(file.string(), ": link '", l->name, "': collision mesh '", m->filename,
                 "' not found (searched the package paths and ", dir.string(),
                 "); expected an existing OBJ or STL file");
          s.mesh_path = resolved->string();
          break;
        }
        default:
          fail(file.string(), ": link '", l->name, "': unsupported collision geometry type ",
               static_cast<int>(c->geometry->type));
      }
      link.collision.push_back(std::move(s));
    }
    for (const urdf::VisualSharedPtr& v : l->visual_array) {
      if (!v || !v->geometry || v->geometry->type != urdf::Geometry::MESH) continue;
      auto m = std::static_pointer_cast<urdf::Mesh>(v->geometry);
      if (!resolve_mesh_uri(m->filename, dir, options.package_paths)) {
        // Visuals are not used for planning, so one missing is no warning; each is kept in
        // `warnings` and logged at debug, and one summary line is logged below.
        const std::string msg = file.string() + ": link '" + l->name + "': visual mesh '" + m->filename +
                                "' not found (ignored: visuals are not used for planning)";
        spdlog::debug("{}", msg);
        if (warnings) warnings->push_back(msg);
        ++missing_visuals;
      }
    }
    link_of[l->name] = static_cast<int>(model.links.size());
    model.links.push_back(std::move(link));
  };
  add_link(root, -1);
  while (!queue.empty()) {
    urdf::LinkConstSharedPtr l = queue.front();
    queue.pop_front();
    for (const urdf::JointSharedPtr& uj : l->child_joints) {
      urdf::LinkConstSharedPtr child = urdf->getLink(uj->child_link_name);
      if (!child)
        fail(file.string(), ": joint '", uj->name, "': child link '", uj->child_link_name,
             "' does not exist");
      planner::Joint j;
      j.name = uj->name;
      j.parent_link = link_of.at(l->name);
      if (!finite(uj->parent_to_joint_origin_transform))
        fail(file.string(), ": joint '", uj->name, "': <origin>: not finite; expected finite xyz and rpy");
      j.origin = to_isometry(uj->parent_to_joint_origin_transform);
      switch (uj->type) {
        case urdf::Joint::REVOLUTE: j.type = JointType::Revolute; break;
        case urdf::Joint::CONTINUOUS: j.type = JointType::Continuous; break;
        case urdf::Joint::PRISMATIC: j.type = JointType::Prismatic; break;
        case urdf::Joint::FIXED: j.type = JointType::Fixed; break;
        default:
          fail(file.string(), ": joint '", uj->name, "': type ", static_cast<int>(uj->type),
               " (floating or planar) is not supported; expected revolute, continuous, "
               "prismatic or fixed");
      }
      if (j.type != JointType::Fixed) {
        Eigen::Vector3d a(uj->axis.x, uj->axis.y, uj->axis.z);
        if (!(a.norm() > 1e-12) || !a.allFinite())
          fail(file.string(), ": joint '", uj->name, "': <axis xyz>: found (", a.transpose(),
               "); expected a finite direction of non-zero length");
        j.axis = a.normalized();
      }
      if (uj->limits) {
        if (j.type == JointType::Revolute || j.type == JointType::Prismatic) {
          j.lower = uj->limits->lower;
          j.upper = uj->limits->upper;
          if (!(j.lower <= j.upper))
            fail(file.string(), ": joint '", uj->name, "': <limit>: lower ", j.lower, ", upper ", j.upper,
                 "; expected lower <= upper (both numbers)");
        }
        if (std::isnan(uj->limits->velocity) || uj->limits->velocity < 0)
          fail(file.string(), ": joint '", uj->name, "': <limit velocity>: found ", uj->limits->velocity,
               "; expected a velocity >= 0 (0: no limit)");
        if (uj->limits->velocity > 0) j.velocity = uj->limits->velocity;
      }
      if (j.type == JointType::Revolute || j.type == JointType::Prismatic)
        j.rest_position = std::clamp(0.0, j.lower, j.upper);
      add_link(child, static_cast<int>(model.joints.size()));
      j.child_link = link_of.at(child->name);
      model.joints.push_back(std::move(j));
      queue.push_back(child);
    }
  }

  std::string tip = options.tip_link;
  if (tip.empty()) {
    // Leaf with the most revolute/continuous joints above it, fewest prismatic on ties.
    int best = -1, best_rev = -1, best_pri = 0;
    for (std::size_t i = 0; i < model.links.size(); ++i) {
      bool leaf = true;
      for (const auto& j : model.joints)
        if (j.parent_link == static_cast<int>(i)) leaf = false;
      if (!leaf) continue;
      int rev = 0, pri = 0;
      for (int l = static_cast<int>(i); model.links[l].parent_joint >= 0;) {
        const auto& j = model.joints[model.links[l].parent_joint];
        if (j.type == JointType::Prismatic) ++pri;
        else if (j.type != JointType::Fixed) ++rev;
        l = j.parent_link;
      }
      if (rev > best_rev || (rev == best_rev && pri < best_pri)) {
        best = static_cast<int>(i);
        best_rev = rev;
        best_pri = pri;
      }
    }
    tip = model.links[best].name;
  }
  try {
    model.set_tip(tip);
  } catch (const Error& e) {
    fail(file.string(), ": ", e.what());
  }
  if (missing_visuals > 0)
    spdlog::info("{}: {} visual mesh{} not found (ignored: visuals are not used for planning; --log-level debug lists them)",
                 file.string(), missing_visuals, missing_visuals == 1 ? "" : "es");
  return model;
}

}  // namespace decant::io
