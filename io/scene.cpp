// Scene JSON: parsing, checking (all problems at once) and resolution (see scene.h).
#include "io/scene.h"

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <set>
#include <sstream>

#include "io/mesh_loader.h"
#include "io/urdf_loader.h"

namespace decant::io {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string join_issues(const std::string& file, const std::vector<SceneIssue>& issues) {
  std::ostringstream os;
  os << file << ": " << issues.size() << (issues.size() == 1 ? " problem" : " problems")
     << " in the scene";
  for (const auto& i : issues) os << "\n" << file << ": " << (i.pointer.empty() ? "/" : i.pointer) << ": " << i.message;
  return os.str();
}

const char* type_name(const json& j) {
  switch (j.type()) {
    case json::value_t::null: return "null";
    case json::value_t::boolean: return "a boolean";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned:
    case json::value_t::number_float: return "a number";
    case json::value_t::string: return "a string";
    case json::value_t::array: return "an array";
    case json::value_t::object: return "an object";
    default: return "a value";
  }
}

std::string found(const json& j) {
  std::string s = j.dump();
  if (s.size() > 60) s = s.substr(0, 57) + "...";
  return "found " + s + " (" + type_name(j) + ")";
}

// Collects issues while walking the JSON.
struct Reader {
  std::string file;
  fs::path dir;
  std::vector<SceneIssue> issues;

  void add(const std::string& ptr, const std::string& msg) { issues.push_back({ptr, msg}); }

  // Reports members of `obj` not in `known`.
  void known_fields(const json& obj, const std::string& ptr, std::initializer_list<const char*> known) {
    if (!obj.is_object()) return;
    std::set<std::string> k(known.begin(), known.end());
    for (auto it = obj.begin(); it != obj.end(); ++it)
      if (!k.count(it.key())) {
        std::string list;
        for (const char* s : known) list += (list.empty() ? "" : ", ") + std::string(s);
        add(ptr + "/" + it.key(), "unknown field; expected one of: " + list);
      }
  }

  const json* member(const json& obj, const char* key) const {
    if (!obj.is_object()) return nullptr;
    auto it = obj.find(key);
    return it == obj.end() ? nullptr : &*it;
  }

  bool object(const json& j, const std::string& ptr) {
    if (j.is_object()) return true;
    add(ptr, found(j) + "; expected an object");
    return false;
  }

  // A number with a check. Missing: `def` (or an issue if there is no default).
  double number(const json& obj, const std::string& ptr, const char* key, std::optional<double> def,
                const std::function<bool(double)>& ok, const std::string& expected) {
    const std::string p = ptr + "/" + key;
    const json* j = member(obj, key);
    if (!j) {
      if (!def) add(p, "missing; expected " + expected);
      return def.value_or(0.0);
    }
    if (!j->is_number()) {
      add(p, found(*j) + "; expected " + expected);
      return def.value_or(0.0);
    }
    const double v = j->get<double>();
    if (!std::isfinite(v) || !ok(v)) {
      add(p, found(*j) + "; expected " + expected);
      return def.value_or(0.0);
    }
    return v;
  }

  long integer(const json& obj, const std::string& ptr, const char* key, long def,
               const std::function<bool(long)>& ok, const std::string& expected) {
    const json* j = member(obj, key);
    if (!j) return def;
    if (!j->is_number_integer() || !ok(j->get<long>())) {
      add(ptr + "/" + key, found(*j) + "; expected " + expected);
      return def;
    }
    return j->get<long>();
  }

  bool boolean(const json& obj, const std::string& ptr, const char* key, bool def) {
    const json* j = member(obj, key);
    if (!j) return def;
    if (!j->is_boolean()) {
      add(ptr + "/" + key, found(*j) + "; expected true or false");
      return def;
    }
    return j->get<bool>();
  }

  std::optional<std::string> string(const json& obj, const std::string& ptr, const char* key,
                                    bool required, const std::string& expected) {
    const json* j = member(obj, key);
    if (!j) {
      if (required) add(ptr + "/" + key, "missing; expected " + expected);
      return std::nullopt;
    }
    if (!j->is_string() || j->get<std::string>().empty()) {
      add(ptr + "/" + key, found(*j) + "; expected " + expected);
      return std::nullopt;
    }
    return j->get<std::string>();
  }

  // A path relative to the scene file that must exist (a file or, with `directory`, a folder).
  std::optional<fs::path> path(const json& obj, const std::string& ptr, const char* key,
                               bool required, const std::string& what, bool directory = false) {
    auto s = string(obj, ptr, key, required, "a path to " + what + " (relative to the scene file)");
    if (!s) return std::nullopt;
    return existing(fs::path(*s), ptr + "/" + key, what, directory);
  }

  std::optional<fs::path> existing(const fs::path& rel, const std::string& ptr,
                                   const std::string& what, bool directory) {
    const fs::path p = rel.is_absolute() ? rel : dir / rel;
    std::error_code ec;
    const bool ok = directory ? fs::is_directory(p, ec) : fs::is_regular_file(p, ec);
    if (!ok) {
      add(ptr, "found \"" + rel.string() + "\": " + (directory ? "folder" : "file") + " not found (" +
                   p.lexically_normal().string() + "); expected " + what);
      return std::nullopt;
    }
    return fs::weakly_canonical(p);
  }

  std::optional<Eigen::VectorXd> vector(const json& obj, const std::string& ptr, const char* key,
                                        int n, const std::string& expected) {
    const json* j = member(obj, key);
    if (!j) return std::nullopt;
    const std::string p = ptr + "/" + key;
    if (!j->is_array() || (n >= 0 && static_cast<int>(j->size()) != n)) {
      add(p, found(*j) + "; expected " + expected);
      return std::nullopt;
    }
    Eigen::VectorXd v(j->size());
    bool ok = true;
    for (std::size_t i = 0; i < j->size(); ++i) {
      if (!(*j)[i].is_number() || !std::isfinite((*j)[i].get<double>())) {
        add(p + "/" + std::to_string(i), found((*j)[i]) + "; expected a number");
        ok = false;
      } else {
        v[static_cast<Eigen::Index>(i)] = (*j)[i].get<double>();
      }
    }
    if (!ok) return std::nullopt;
    return v;
  }

  Eigen::Isometry3d pose(const json& obj, const std::string& ptr, const char* key) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    const json* j = member(obj, key);
    if (!j) return T;
    const std::string p = ptr + "/" + key;
    if (!object(*j, p)) return T;
    known_fields(*j, p, {"xyz", "rpy"});
    if (auto xyz = vector(*j, p, "xyz", 3, "[x, y, z] in metres")) T.translation() = *xyz;
    if (auto rpy = vector(*j, p, "rpy", 3, "[roll, pitch, yaw] in radians"))
      T.linear() = (Eigen::AngleAxisd((*rpy)[2], Eigen::Vector3d::UnitZ()) *
                    Eigen::AngleAxisd((*rpy)[1], Eigen::Vector3d::UnitY()) *
                    Eigen::AngleAxisd((*rpy)[0], Eigen::Vector3d::UnitX()))
                       .toRotationMatrix();
    return T;
  }
};

// "at line L, column C, near `…`": where a parse error is, with the text around it, so
// that the message names the field even when the JSON is not valid.
std::string where_in_text(const std::string& text, std::size_t byte) {
  const std::size_t at = std::min(byte > 0 ? byte - 1 : 0, text.size());
  std::size_t line = 1, col = 1;
  for (std::size_t i = 0; i < at; ++i) {
    if (text[i] == '\n') {
      ++line;
      col = 1;
    } else {
      ++col;
    }
  }
  const std::size_t b = at > 30 ? at - 30 : 0;
  // Control characters and bytes >= 0x80 are shown as \xHH: a binary file's NUL would end
  // the message (what() is a C string) and its bytes would garble a terminal
  // (tests/io/bad_input_test.cpp, SceneBinaryGarbage).
  std::string near;
  for (const char c : text.substr(b, std::min<std::size_t>(50, text.size() - b))) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '\n' || c == '\r' || c == '\t') near += ' ';
    else if (u < 0x20 || u >= 0x7f) {
      static const char* const hex = "0123456789abcdef";
      near += "\\x";
      near += hex[u >> 4];
      near += hex[u & 15];
    } else near += c;
  }
  return "at line " + std::to_string(line) + ", column " + std::to_string(col) + ", near `" + near + "`";
}

// The largest scene extent accepted (m): beyond it level sets sampled at the liquid's voxel
// would overflow their int coordinates (and no pouring scene is a kilometre wide).
constexpr double kMaxExtent = 1000.0;
// At most this many rows N = T/Δt + 1: the trajectory, its energies and the optimizer's
// L-BFGS history are O(N·D); 10^6 rows of 7 joints are already ~1 GB of L-BFGS memory.
constexpr double kMaxSteps = 1e6;
// Particle ids are 32-bit (engine/fluid_state.h).
constexpr long kMaxParticles = 4'000'000'000L;
// Container analysis voxels (dense bounding box): 100× the automatic choice's 4·10^6.
constexpr double kMaxAnalysisVoxels = 4e8;

const auto positive = [](double v) { return v > 0; };
const auto non_negative = [](double v) { return v >= 0; };

planner::ContainerShapeParams read_shape(Reader& r, const json& g, const std::string& p) {
  planner::ContainerShapeParams s;
  if (!r.object(g, p)) return s;
  r.known_fields(g, p, {"shape", "height", "radius", "bottom_radius", "wall", "bottom", "neck_radius",
                        "neck_length", "shoulder_length", "handle_radius", "segments"});
  auto name = r.string(g, p, "shape", true, "one of: bottle, cup, glass, bowl, tank");
  if (!name) return s;
  try {
    s = planner::default_shape(*name);
  } catch (const Error& e) {
    r.add(p + "/shape", "found \"" + *name + "\"; expected one of: bottle, cup, glass, bowl, tank");
    return s;
  }
  s.height = r.number(g, p, "height", s.height, positive, "a height > 0 (m)");
  s.radius = r.number(g, p, "radius", s.radius, positive, "a radius > 0 (m)");
  s.bottom_radius = r.number(g, p, "bottom_radius", s.bottom_radius, non_negative, "a radius >= 0 (m)");
  s.wall = r.number(g, p, "wall", s.wall, positive, "a wall thickness > 0 (m)");
  s.bottom = r.number(g, p, "bottom", s.bottom, positive, "a base thickness > 0 (m)");
  s.neck_radius = r.number(g, p, "neck_radius", s.neck_radius, positive, "a radius > 0 (m)");
  s.neck_length = r.number(g, p, "neck_length", s.neck_length, positive, "a length > 0 (m)");
  s.shoulder_length = r.number(g, p, "shoulder_length", s.shoulder_length, positive, "a length > 0 (m)");
  s.handle_radius = r.number(g, p, "handle_radius", s.handle_radius, positive, "a radius > 0 (m)");
  s.segments = static_cast<int>(r.integer(g, p, "segments", s.segments,
                                          [](long v) { return v >= 8 && v <= 1024; }, "an integer 8..1024"));
  return s;
}

std::optional<FillSpec> read_fill(Reader& r, const json& obj, const std::string& ptr) {
  const json* f = r.member(obj, "fill");
  if (!f) return std::nullopt;
  const std::string p = ptr + "/fill";
  if (!r.object(*f, p)) return std::nullopt;
  r.known_fields(*f, p, {"fraction", "height", "particles"});
  if (f->size() != 1) {
    r.add(p, found(*f) + "; expected exactly one of {\"fraction\": 0..1}, {\"height\": m}, {\"particles\": n}");
    return std::nullopt;
  }
  FillSpec s;
  if (f->contains("fraction")) {
    s.kind = FillSpec::Kind::Fraction;
    s.value = r.number(*f, p, "fraction", 0.5, [](double v) { return v > 0 && v <= 1; },
                       "a fraction of the cavity in (0, 1]");
  } else if (f->contains("height")) {
    s.kind = FillSpec::Kind::Height;
    s.value = r.number(*f, p, "height", 0.0, positive, "a fill height > 0 (m, container frame)");
  } else if (f->contains("particles")) {
    s.kind = FillSpec::Kind::Particles;
    s.value = static_cast<double>(r.integer(*f, p, "particles", 1, [](long v) { return v > 0 && v <= kMaxParticles; },
                                            "a particle count 1..4e9 (particle ids are 32-bit)"));
  }
  return s;
}

std::optional<ContainerSpec> read_container(Reader& r, const json& c, const std::string& p,
                                            const std::string& name, bool with_pose, bool with_fill) {
  if (!r.object(c, p)) return std::nullopt;
  std::vector<const char*> known{"name", "mesh", "generated", "scale", "voxel_size"};
  if (with_pose) known.push_back("pose");
  if (with_fill) known.push_back("fill");
  {
    std::set<std::string> k(known.begin(), known.end());
    for (auto it = c.begin(); it != c.end(); ++it)
      if (!k.count(it.key())) {
        std::string list;
        for (const char* s : known) list += (list.empty() ? "" : ", ") + std::string(s);
        r.add(p + "/" + it.key(), "unknown field; expected one of: " + list);
      }
  }
  ContainerSpec s;
  s.name = r.string(c, p, "name", false, "a name").value_or(name);
  const bool has_mesh = c.contains("mesh"), has_gen = c.contains("generated");
  if (has_mesh == has_gen) {
    r.add(p, std::string(has_mesh ? "both \"mesh\" and \"generated\"" : "neither \"mesh\" nor \"generated\"") +
                 "; expected exactly one: a mesh file (OBJ/STL) or a generated shape");
    return std::nullopt;
  }
  bool ok = true;
  if (has_mesh) {
    auto m = r.path(c, p, "mesh", true, "a container mesh (.obj or .stl)");
    if (m) s.mesh = *m;
    else ok = false;
    if (auto sc = r.vector(c, p, "scale", 3, "[sx, sy, sz], each > 0")) {
      if ((sc->array() > 0).all() && (sc->array() <= kMaxExtent).all()) s.scale = *sc;
      else r.add(p + "/scale", found(c["scale"]) + "; expected [sx, sy, sz], each in (0, 1000]");
    }
  } else {
    const auto before = r.issues.size();
    s.generated = read_shape(r, c["generated"], p + "/generated");
    ok = r.issues.size() == before;
  }
  s.voxel_size = r.number(c, p, "voxel_size", 0.0, non_negative, "a voxel size >= 0 (m; 0: automatic)");
  if (with_pose) s.pose = r.pose(c, p, "pose");
  if (with_fill) s.fill = read_fill(r, c, p);
  if (!ok) return std::nullopt;
  return s;
}

// Loads the surface and analyses it; issues go to the container's pointer.
void resolve_container(Reader& r, ContainerSpec& s, const std::string& p, bool analyse) {
  const std::string where = s.generated ? p + "/generated" : p + "/mesh";
  try {
    if (s.generated) {
      s.surface = planner::make_container(*s.generated);
    } else {
      auto loaded = load_mesh(s.mesh, s.scale);
      s.surface = std::move(loaded.mesh);
      if (!loaded.defects.watertight())
        spdlog::warn("{}: {}: {}: {}", r.file, where, s.mesh.string(), loaded.defects.describe());
    }
  } catch (const Error& e) {
    r.add(where, e.what());
    return;
  }
  if (!analyse) return;
  if (s.voxel_size > 0) {
    const Eigen::Vector3d e = s.surface.bounds().sizes();
    const double voxels = (e.x() / s.voxel_size + 1) * (e.y() / s.voxel_size + 1) * (e.z() / s.voxel_size + 1);
    if (!(voxels <= kMaxAnalysisVoxels)) {
      r.add(p + "/voxel_size", "found " + std::to_string(s.voxel_size) + " m: the analysis would need " +
                                   std::to_string(voxels) + " voxels over the container's " + std::to_string(e.x()) +
                                   " x " + std::to_string(e.y()) + " x " + std::to_string(e.z()) +
                                   " m; expected a voxel giving at most 4e8 (0: automatic)");
      return;
    }
  }
  try {
    planner::ContainerAnalysisOptions o;
    o.voxel_size = s.voxel_size;
    o.name = s.generated ? "generated " + s.generated->shape : s.mesh.string();
    s.geometry = planner::analyse_container(s.surface, o);
  } catch (const Error& e) {
    r.add(where, e.what());
    return;
  }
  if (s.fill && s.fill->kind == FillSpec::Kind::Height &&
      !(s.fill->value > s.geometry->bounds.min().z() && s.fill->value <= s.geometry->rim_height + 1e-9))
    r.add(p + "/fill/height", "found " + std::to_string(s.fill->value) + "; expected a height between the container's base (" +
                                  std::to_string(s.geometry->bounds.min().z()) + " m) and its rim (" +
                                  std::to_string(s.geometry->rim_height) + " m)");
}

BoxSpec read_box(Reader& r, const json& b, const std::string& p, const std::string& def_name) {
  BoxSpec s;
  if (!r.object(b, p)) return s;
  r.known_fields(b, p, {"name", "size", "pose"});
  s.name = r.string(b, p, "name", false, "a name").value_or(def_name);
  if (auto sz = r.vector(b, p, "size", 3, "[x, y, z] full extents > 0 (m)")) {
    if ((sz->array() > 0).all() && (sz->array() <= kMaxExtent).all()) s.size = *sz;
    else r.add(p + "/size", found(b["size"]) + "; expected [x, y, z] full extents in (0, 1000] m");
  } else if (!b.contains("size")) {
    r.add(p + "/size", "missing; expected [x, y, z] full extents > 0 (m)");
  }
  s.pose = r.pose(b, p, "pose");
  return s;
}

template <class F>
void each(Reader& r, const json& obj, const std::string& ptr, const char* key, F&& f) {
  const json* a = r.member(obj, key);
  if (!a) return;
  if (!a->is_array()) {
    r.add(ptr + "/" + key, found(*a) + "; expected an array");
    return;
  }
  for (std::size_t i = 0; i < a->size(); ++i) f((*a)[i], ptr + "/" + key + "/" + std::to_string(i), i);
}

void read_robot(Reader& r, const json& j, Scene& sc) {
  const std::string p = "/robot";
  if (!r.object(j, p)) return;
  r.known_fields(j, p, {"urdf", "package_paths", "base_pose", "end_effector", "grasp", "start",
                        "max_spheres_per_link", "spheres"});
  RobotSpec rs;
  auto urdf = r.path(j, p, "urdf", true, "a URDF file");
  each(r, j, p, "package_paths", [&](const json& e, const std::string& ep, std::size_t) {
    if (!e.is_string()) {
      r.add(ep, found(e) + "; expected a folder path");
      return;
    }
    if (auto d = r.existing(fs::path(e.get<std::string>()), ep, "a package search folder", true))
      rs.package_paths.push_back(*d);
  });
  rs.base_pose = r.pose(j, p, "base_pose");
  auto ee = r.string(j, p, "end_effector", true, "the name of the link that holds the source container");
  rs.grasp = r.pose(j, p, "grasp");
  auto start = r.vector(j, p, "start", -1, "an array of joint positions (rad or m), one per joint");
  rs.max_spheres_per_link = static_cast<int>(r.integer(j, p, "max_spheres_per_link", 12,
                                                       [](long v) { return v >= 1 && v <= 256; }, "an integer 1..256"));
  struct Pending { std::string link; Eigen::Vector3d c; double radius; std::string ptr; };
  std::vector<Pending> spheres;
  each(r, j, p, "spheres", [&](const json& e, const std::string& ep, std::size_t) {
    if (!r.object(e, ep)) return;
    r.known_fields(e, ep, {"link", "centre", "radius"});
    auto link = r.string(e, ep, "link", true, "a link name");
    auto c = r.vector(e, ep, "centre", 3, "[x, y, z] in the link frame (m)");
    const double rad = r.number(e, ep, "radius", std::nullopt, positive, "a radius > 0 (m)");
    if (link && c) spheres.push_back({*link, *c, rad, ep});
  });
  if (!urdf) return;
  rs.urdf = *urdf;
  try {
    UrdfOptions uo;
    uo.package_paths = rs.package_paths;
    std::vector<std::string> warnings;
    rs.model = load_urdf(rs.urdf, uo, &warnings);
  } catch (const Error& e) {
    r.add(p + "/urdf", e.what());
    return;
  }
  rs.model.base_pose = rs.base_pose;
  if (ee) {
    bool known = false;
    for (const auto& l : rs.model.links) known = known || l.name == *ee;
    if (!known) {
      std::string names;
      for (const auto& l : rs.model.links) names += (names.empty() ? "" : ", ") + l.name;
      r.add(p + "/end_effector", "found \"" + *ee + "\": no such link in " + rs.urdf.filename().string() +
                                     "; expected one of: " + names);
      return;
    }
    try {
      rs.model.set_tip(*ee);
      rs.end_effector = *ee;
    } catch (const Error& e) {
      r.add(p + "/end_effector", e.what());
      return;
    }
  }
  const int D = rs.model.dofs();
  rs.start = Eigen::VectorXd::Zero(D);
  if (start) {
    if (start->size() != D) {
      r.add(p + "/start", "found " + std::to_string(start->size()) + " joint positions; expected " +
                              std::to_string(D) + " (one per movable joint from the base to '" +
                              rs.model.links[rs.model.tip_link].name + "')");
    } else {
      rs.start = *start;
      const auto lo = rs.model.lower_limits(), hi = rs.model.upper_limits();
      const auto names = rs.model.dof_names();
      for (int d = 0; d < D; ++d)
        if (rs.start[d] < lo[d] || rs.start[d] > hi[d])
          r.add(p + "/start/" + std::to_string(d),
                "found " + std::to_string(rs.start[d]) + " for joint '" + names[d] + "'; expected within its limits [" +
                    std::to_string(lo[d]) + ", " + std::to_string(hi[d]) + "]");
    }
  }
  for (const auto& s : spheres) {
    int link = -1;
    for (std::size_t l = 0; l < rs.model.links.size(); ++l)
      if (rs.model.links[l].name == s.link) link = static_cast<int>(l);
    if (link < 0) {
      r.add(s.ptr + "/link", "found \"" + s.link + "\": no such link; expected a link of the robot");
      continue;
    }
    rs.spheres.push_back({link, s.c, s.radius, false});
  }
  sc.robot = std::move(rs);
}

}  // namespace

SceneError::SceneError(std::string file, std::vector<SceneIssue> issues)
    : Error(join_issues(file, issues)), file_(std::move(file)), issues_(std::move(issues)) {}

kernels::TriangleMesh Scene::static_obstacles_world() const {
  kernels::TriangleMesh out;
  for (const auto& b : boxes) {
    auto m = kernels::box_mesh(b.size);
    m.transform(b.pose);
    out.append(m);
  }
  for (const auto& m : meshes) {
    auto s = m.surface;
    s.transform(m.pose);
    out.append(s);
  }
  auto add_container = [&](const ContainerSpec& c) {
    auto s = c.surface;
    s.transform(c.pose);
    out.append(s);
  };
  if (target) add_container(*target);
  for (const auto& c : containers) add_container(c);
  return out;
}

Scene parse_scene(const std::string& text, const fs::path& file, const SceneOptions& options) {
  Reader r;
  r.file = file.string();
  r.dir = fs::absolute(file).parent_path();
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    // parse_error knows the byte; a number overflow (out_of_range 406) only names the
    // number ("number overflow parsing '1e999'"): find it in the text.
    std::size_t byte = 0;
    if (const auto* pe = dynamic_cast<const json::parse_error*>(&e)) {
      byte = pe->byte;
    } else {
      const std::string w = e.what();
      const auto a = w.find('\''), b = w.rfind('\'');
      if (a != std::string::npos && b > a) {
        const auto at = text.find(w.substr(a + 1, b - a - 1));
        if (at != std::string::npos) byte = at + 1;
      }
    }
    throw SceneError(r.file, {{"", "not valid JSON " + where_in_text(text, byte) + " (" + e.what() +
                                       "); expected a JSON object (no NaN/Infinity, no trailing commas, "
                                       "numbers within ±1.8e308)"}});
  }
  Scene sc;
  sc.file = fs::absolute(file);
  if (!r.object(j, "")) throw SceneError(r.file, r.issues);
  r.known_fields(j, "", {"name", "gravity", "robot", "source", "target", "obstacles", "liquid", "time",
                         "planner", "outputs", "description"});
  sc.name = r.string(j, "", "name", false, "a name").value_or(file.stem().string());
  if (auto g = r.vector(j, "", "gravity", 3, "[gx, gy, gz] (m/s²)")) sc.gravity = *g;

  if (const json* rj = r.member(j, "robot")) read_robot(r, *rj, sc);
  if (const json* s = r.member(j, "source")) {
    if (!r.member(j, "robot"))
      r.add("/source", "a source container without a robot; expected \"robot\" (it holds the source), or "
                       "a static container under /obstacles/containers");
    sc.source = read_container(r, *s, "/source", "source", false, true);
    if (sc.source && !sc.source->fill) sc.source->fill = FillSpec{};
  }
  if (const json* t = r.member(j, "target")) sc.target = read_container(r, *t, "/target", "target", true, false);

  if (const json* o = r.member(j, "obstacles")) {
    if (r.object(*o, "/obstacles")) {
      r.known_fields(*o, "/obstacles", {"boxes", "meshes", "containers"});
      each(r, *o, "/obstacles", "boxes", [&](const json& b, const std::string& p, std::size_t i) {
        sc.boxes.push_back(read_box(r, b, p, "box" + std::to_string(i)));
      });
      each(r, *o, "/obstacles", "meshes", [&](const json& m, const std::string& p, std::size_t i) {
        if (!r.object(m, p)) return;
        r.known_fields(m, p, {"name", "mesh", "scale", "pose"});
        MeshSpec ms;
        ms.name = r.string(m, p, "name", false, "a name").value_or("mesh" + std::to_string(i));
        if (auto sc2 = r.vector(m, p, "scale", 3, "[sx, sy, sz], each > 0")) {
          if ((sc2->array() > 0).all() && (sc2->array() <= kMaxExtent).all()) ms.scale = *sc2;
          else r.add(p + "/scale", found(m["scale"]) + "; expected [sx, sy, sz], each in (0, 1000]");
        }
        ms.pose = r.pose(m, p, "pose");
        auto f = r.path(m, p, "mesh", true, "an obstacle mesh (.obj or .stl)");
        if (!f) return;
        ms.file = *f;
        try {
          auto loaded = load_mesh(ms.file, ms.scale);
          ms.surface = std::move(loaded.mesh);
          ms.defects = loaded.defects;
        } catch (const Error& e) {
          r.add(p + "/mesh", e.what());
          return;
        }
        sc.meshes.push_back(std::move(ms));
      });
      each(r, *o, "/obstacles", "containers", [&](const json& c, const std::string& p, std::size_t i) {
        if (auto cs = read_container(r, c, p, "container" + std::to_string(i), true, true)) {
          resolve_container(r, *cs, p, options.analyse_containers);
          sc.containers.push_back(std::move(*cs));
        }
      });
    }
  }
  if (sc.source) resolve_container(r, *sc.source, "/source", options.analyse_containers);
  if (sc.target) resolve_container(r, *sc.target, "/target", options.analyse_containers);
  if (sc.robot && !sc.source)
    r.add("/source", "missing; expected the source container the robot holds (a planning scene needs one)");
  if (sc.robot && !sc.target)
    r.add("/target", "missing; expected the target container (a planning scene needs one)");

  if (const json* l = r.member(j, "liquid")) {
    const std::string p = "/liquid";
    if (r.object(*l, p)) {
      r.known_fields(*l, p, {"viscosity", "density", "particle_spacing", "particle_count", "flip_ratio", "boxes"});
      auto& q = sc.liquid;
      q.viscosity = r.number(*l, p, "viscosity", q.viscosity, non_negative, "a dynamic viscosity >= 0 (Pa·s)");
      q.density = r.number(*l, p, "density", q.density, positive, "a density > 0 (kg/m³)");
      q.particle_spacing = r.number(*l, p, "particle_spacing", 0.0, non_negative, "a spacing >= 0 (m; 0: automatic)");
      q.particle_count = r.integer(*l, p, "particle_count", 0, [](long v) { return v >= 0 && v <= kMaxParticles; },
                                   "an integer 0..4e9 (particle ids are 32-bit)");
      if (q.particle_spacing > 0 && q.particle_count > 0)
        r.add(p, "both particle_spacing and particle_count; expected at most one of them");
      q.flip_ratio = r.number(*l, p, "flip_ratio", q.flip_ratio, [](double v) { return v >= 0 && v <= 1; },
                              "a FLIP/PIC blend in [0, 1]");
      each(r, *l, p, "boxes", [&](const json& b, const std::string& bp, std::size_t i) {
        q.boxes.push_back(read_box(r, b, bp, "liquid" + std::to_string(i)));
      });
    }
  }
  if (sc.liquid.particle_spacing == 0 && sc.liquid.particle_count == 0) sc.liquid.particle_spacing = 0.005;
  {
    bool any_liquid = sc.source.has_value() || !sc.liquid.boxes.empty();
    for (const auto& c : sc.containers) any_liquid = any_liquid || c.fill.has_value();
    if (!any_liquid)
      r.add("/liquid", "no liquid: expected a source container, liquid boxes (/liquid/boxes) or a static "
                       "container with a fill (/obstacles/containers/N/fill)");
  }

  if (const json* t = r.member(j, "time")) {
    const std::string p = "/time";
    if (r.object(*t, p)) {
      r.known_fields(*t, p, {"duration", "dt", "phase1"});
      sc.time.duration = r.number(*t, p, "duration", sc.time.duration, positive, "a duration T > 0 (s)");
      sc.time.dt = r.number(*t, p, "dt", sc.time.dt, positive, "a time step Δt > 0 (s)");
      sc.time.phase1 = r.number(*t, p, "phase1", sc.time.phase1, positive, "a phase-1 duration T_P1 > 0 (s)");
    }
  }
  if (sc.time.dt > sc.time.duration)
    r.add("/time/dt", "found " + std::to_string(sc.time.dt) + "; expected Δt <= T = " + std::to_string(sc.time.duration));
  if (sc.time.dt > 0 && sc.time.duration / sc.time.dt + 1 > kMaxSteps)
    r.add("/time/dt", "found " + std::to_string(sc.time.dt) + " with T = " + std::to_string(sc.time.duration) +
                          " s: " + std::to_string(sc.time.duration / sc.time.dt + 1) +
                          " steps; expected at most 1e6 steps (N = T/Δt + 1)");
  if (sc.robot && sc.time.phase1 >= sc.time.duration)
    r.add("/time/phase1", "found " + std::to_string(sc.time.phase1) + "; expected T_P1 < T = " +
                              std::to_string(sc.time.duration));

  if (const json* pl = r.member(j, "planner")) {
    const std::string p = "/planner";
    if (r.object(*pl, p)) {
      r.known_fields(*pl, p, {"hint_weight_pass1", "hint_weight_pass2", "window", "fit_epsilon",
                              "max_iterations", "stop_epsilon", "safety_margin", "trust_weight", "guide_weight",
                              "accept_tolerance", "stop_outcome", "pour_tilt",
                              "end_tilt", "tilt_weight", "hold_weight", "spill_tilt", "spill_radius",
                              "spill_weight"});
      auto& q = sc.planner;
      q.hint_weight_pass1 = r.number(*pl, p, "hint_weight_pass1", q.hint_weight_pass1, non_negative, "a weight w >= 0");
      q.hint_weight_pass2 = r.number(*pl, p, "hint_weight_pass2", q.hint_weight_pass2, non_negative, "a weight w >= 0");
      q.window = static_cast<int>(r.integer(*pl, p, "window", q.window, [](long v) { return v >= 3 && v <= 100000; },
                                            "a window K of 3..100000 steps (a parabola needs 3)"));
      q.fit_epsilon = r.number(*pl, p, "fit_epsilon", q.fit_epsilon, positive, "an error threshold ε > 0 (m)");
      q.max_iterations = static_cast<int>(r.integer(*pl, p, "max_iterations", q.max_iterations,
                                                    [](long v) { return v >= 0 && v <= 1000; }, "an integer 0..1000"));
      q.stop_epsilon = r.number(*pl, p, "stop_epsilon", q.stop_epsilon, positive, "a stopping threshold > 0 (rad)");
      q.safety_margin = r.number(*pl, p, "safety_margin", q.safety_margin, non_negative, "a margin >= 0 (m)");
      q.trust_weight = r.number(*pl, p, "trust_weight", q.trust_weight, non_negative, "a weight w >= 0 (1/rad²)");
      q.guide_weight = r.number(*pl, p, "guide_weight", q.guide_weight, positive, "a weight w > 0 (1/m)");
      q.accept_tolerance = r.number(*pl, p, "accept_tolerance", q.accept_tolerance,
                                    [](double v) { return v >= 0 && v < 1; },
                                    "a fraction of the particles in [0, 1)");
      q.stop_outcome = r.number(*pl, p, "stop_outcome", q.stop_outcome, [](double v) { return v >= 0 && v < 1; },
                                "a fraction of the particles in [0, 1) (0: off)");
      const auto open_tilt = [](double v) { return v > 0 && v < 3.14159265358979323846; };
      const auto closed_tilt = [](double v) { return v >= 0 && v <= 3.14159265358979323846; };
      q.pour_tilt = r.number(*pl, p, "pour_tilt", q.pour_tilt, open_tilt,
                             "a tilt of the container axis from up in (0, π) rad (π/2: horizontal)");
      q.end_tilt = r.number(*pl, p, "end_tilt", q.pour_tilt, closed_tilt,
                            "a tilt of the container axis from up in [0, π] rad");
      q.tilt_weight = r.number(*pl, p, "tilt_weight", q.tilt_weight, non_negative, "a weight w >= 0");
      q.hold_weight = r.number(*pl, p, "hold_weight", q.hold_weight, non_negative, "a weight w >= 0 (1/m²)");
      q.spill_tilt = r.number(*pl, p, "spill_tilt", q.spill_tilt, open_tilt,
                              "a tilt of the container axis from up in (0, π) rad");
      q.spill_radius = r.number(*pl, p, "spill_radius", q.spill_radius, positive, "a radius > 0 (m)");
      q.spill_weight = r.number(*pl, p, "spill_weight", q.spill_weight, non_negative, "a weight w >= 0");
    }
  }

  sc.outputs.directory = r.dir / (sc.name + ".out");
  if (const json* o = r.member(j, "outputs")) {
    const std::string p = "/outputs";
    if (r.object(*o, p)) {
      r.known_fields(*o, p, {"directory", "frames", "frame_every", "trajectory"});
      if (auto d = r.string(*o, p, "directory", false, "an output folder (relative to the scene file)"))
        sc.outputs.directory = fs::path(*d).is_absolute() ? fs::path(*d) : (r.dir / *d).lexically_normal();
      sc.outputs.frames = r.boolean(*o, p, "frames", true);
      sc.outputs.frame_every = static_cast<int>(r.integer(*o, p, "frame_every", 1,
                                                          [](long v) { return v >= 1 && v <= 1000000000; },
                                                          "an integer 1..1e9"));
      sc.outputs.trajectory = r.boolean(*o, p, "trajectory", true);
    }
  }
  if (!r.issues.empty()) throw SceneError(r.file, r.issues);
  return sc;
}

Scene load_scene(const fs::path& file, const SceneOptions& options) {
  std::error_code ec;
  if (!fs::is_regular_file(file, ec))
    throw SceneError(file.string(), {{"", "scene file not found; expected a readable JSON file"}});
  errno = 0;
  std::ifstream in(file);
  if (!in)  // exists but cannot be opened: permissions (tests/io/bad_input_test.cpp, Unreadable)
    throw SceneError(file.string(), {{"", std::string("cannot read the scene file (") +
                                              (errno ? std::strerror(errno) : "open failed") +
                                              "); expected a readable JSON file"}});
  std::stringstream ss;
  ss << in.rdbuf();
  if (!in && !in.eof()) throw SceneError(file.string(), {{"", "cannot read the scene file; expected a readable JSON file"}});
  return parse_scene(ss.str(), file, options);
}

namespace {
json pose_json(const Eigen::Isometry3d& T) {
  const Eigen::Vector3d t = T.translation();
  const Eigen::Matrix3d R = T.linear();
  // URDF rpy from R = Rz(y) Ry(p) Rx(r).
  const double pitch = std::asin(std::clamp(-R(2, 0), -1.0, 1.0));
  const double roll = std::atan2(R(2, 1), R(2, 2)), yaw = std::atan2(R(1, 0), R(0, 0));
  return {{"xyz", {t.x(), t.y(), t.z()}}, {"rpy", {roll, pitch, yaw}}};
}
json vec(const Eigen::VectorXd& v) {
  json a = json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v[i]);
  return a;
}
json container_json(const ContainerSpec& c) {
  json j;
  j["name"] = c.name;
  if (c.generated) j["generated"] = c.generated->shape;
  else j["mesh"] = c.mesh.string();
  j["pose"] = pose_json(c.pose);
  if (c.geometry) {
    const auto& g = *c.geometry;
    j["opening_centre"] = vec(g.opening_centre);
    j["opening_axis"] = vec(g.opening_frame.linear().col(2));
    j["rim_height"] = g.rim_height;
    j["cavity_volume"] = g.cavity_volume;
    j["voxel_size"] = g.voxel_size;
    j["defects"] = g.defects.describe();
    j["level_set"] = g.report;
  }
  if (c.fill) {
    static const char* kinds[] = {"fraction", "height", "particles"};
    j["fill"] = {{kinds[static_cast<int>(c.fill->kind)], c.fill->value}};
  }
  return j;
}
}  // namespace

std::string describe_scene(const Scene& s) {
  json j;
  j["file"] = s.file.string();
  j["name"] = s.name;
  j["gravity"] = vec(s.gravity);
  if (s.robot) {
    const auto& r = *s.robot;
    json rj;
    rj["urdf"] = r.urdf.string();
    rj["name"] = r.model.name;
    rj["end_effector"] = r.end_effector;
    rj["dofs"] = r.model.dofs();
    rj["joints"] = r.model.dof_names();
    rj["start"] = vec(r.start);
    rj["base_pose"] = pose_json(r.base_pose);
    rj["grasp"] = pose_json(r.grasp);
    rj["sphere_overrides"] = r.spheres.size();
    j["robot"] = rj;
  } else {
    j["robot"] = nullptr;
  }
  if (s.source) j["source"] = container_json(*s.source);
  if (s.target) j["target"] = container_json(*s.target);
  json ob;
  ob["boxes"] = json::array();
  for (const auto& b : s.boxes) ob["boxes"].push_back({{"name", b.name}, {"size", vec(b.size)}, {"pose", pose_json(b.pose)}});
  ob["meshes"] = json::array();
  for (const auto& m : s.meshes)
    ob["meshes"].push_back({{"name", m.name}, {"mesh", m.file.string()}, {"defects", m.defects.describe()}});
  ob["containers"] = json::array();
  for (const auto& c : s.containers) ob["containers"].push_back(container_json(c));
  j["obstacles"] = ob;
  j["liquid"] = {{"viscosity", s.liquid.viscosity}, {"density", s.liquid.density},
                 {"particle_spacing", s.liquid.particle_spacing}, {"particle_count", s.liquid.particle_count},
                 {"flip_ratio", s.liquid.flip_ratio}, {"boxes", s.liquid.boxes.size()}};
  j["time"] = {{"duration", s.time.duration}, {"dt", s.time.dt}, {"phase1", s.time.phase1},
               {"steps", static_cast<long>(std::lround(s.time.duration / s.time.dt)) + 1}};
  j["planner"] = {{"hint_weight_pass1", s.planner.hint_weight_pass1}, {"hint_weight_pass2", s.planner.hint_weight_pass2},
                  {"window", s.planner.window}, {"fit_epsilon", s.planner.fit_epsilon},
                  {"max_iterations", s.planner.max_iterations}, {"stop_epsilon", s.planner.stop_epsilon}, {"trust_weight", s.planner.trust_weight},
                  {"guide_weight", s.planner.guide_weight}, {"accept_tolerance", s.planner.accept_tolerance},
                  {"stop_outcome", s.planner.stop_outcome},
                  {"safety_margin", s.planner.safety_margin}, {"pour_tilt", s.planner.pour_tilt},
                  {"end_tilt", s.planner.end_tilt}, {"tilt_weight", s.planner.tilt_weight},
                  {"hold_weight", s.planner.hold_weight}, {"spill_tilt", s.planner.spill_tilt},
                  {"spill_radius", s.planner.spill_radius}, {"spill_weight", s.planner.spill_weight}};
  j["outputs"] = {{"directory", s.outputs.directory.string()}, {"frames", s.outputs.frames},
                  {"frame_every", s.outputs.frame_every}, {"trajectory", s.outputs.trajectory}};
  return j.dump(2);
}

}  // namespace decant::io
