// Parametric containers (see container_shapes.h).
#include "planner/container_shapes.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "kernels/error.h"

namespace decant::planner {

namespace {

using Profile = std::vector<Eigen::Vector2d>;  // (r, z)

// Outer wall from the base edge (bottom radius, 0) up to the rim (radius, height).
Profile outer_profile(const ContainerShapeParams& p) {
  Profile o;
  const double H = p.height, R = p.radius;
  const double rb = p.bottom_radius > 0 ? p.bottom_radius : R;
  if (p.shape == "bottle") {
    const double rn = p.neck_radius + p.wall;
    const double z1 = H - p.neck_length, z0 = z1 - p.shoulder_length;
    o.push_back({R, 0});
    o.push_back({R, z0});
    const int n = 8;  // cosine shoulder
    for (int k = 1; k < n; ++k) {
      const double s = static_cast<double>(k) / n;
      o.push_back({rn + (R - rn) * 0.5 * (1 + std::cos(M_PI * s)), z0 + s * (z1 - z0)});
    }
    o.push_back({rn, z1});
    o.push_back({rn, H});
  } else if (p.shape == "bowl") {
    const int n = 12;  // quarter ellipse: flat at the base, vertical at the rim
    for (int k = 0; k <= n; ++k) {
      const double s = 0.5 * M_PI * k / n;
      o.push_back({rb + (R - rb) * std::sin(s), H * (1 - std::cos(s))});
    }
  } else {  // glass, cup: a (possibly tapered) straight wall
    o.push_back({rb, 0});
    o.push_back({R, H});
  }
  return o;
}

double radius_at(const Profile& o, double z) {
  for (std::size_t i = 1; i < o.size(); ++i)
    if (z <= o[i].y() || i + 1 == o.size()) {
      const double dz = o[i].y() - o[i - 1].y();
      const double t = dz > 0 ? std::clamp((z - o[i - 1].y()) / dz, 0.0, 1.0) : 1.0;
      return o[i - 1].x() + t * (o[i].x() - o[i - 1].x());
    }
  return o.back().x();
}

// Inner wall from the rim down to the cavity floor: the outer radius minus the wall at
// the same heights, above the base.
Profile inner_profile(const ContainerShapeParams& p, const Profile& o) {
  Profile in;
  for (auto it = o.rbegin(); it != o.rend(); ++it)
    if (it->y() > p.bottom + 1e-12) in.push_back({it->x() - p.wall, it->y()});
  in.push_back({radius_at(o, p.bottom) - p.wall, p.bottom});
  return in;
}

void check(const ContainerShapeParams& p) {
  auto need = [&](bool ok, const char* field, double v, const char* expected) {
    if (!ok) fail("container '", p.shape, "': ", field, " = ", v, "; expected ", expected);
  };
  need(p.height > 0, "height", p.height, "> 0");
  need(p.radius > 0, "radius", p.radius, "> 0");
  need(p.wall > 0 && p.wall < p.radius, "wall", p.wall, "0 < wall < radius");
  need(p.bottom > 0 && p.bottom < p.height, "bottom", p.bottom, "0 < bottom < height");
  need(p.segments >= 8 && p.segments <= 1024, "segments", p.segments, "8..1024");
  need(p.bottom_radius >= 0, "bottom_radius", p.bottom_radius, ">= 0 (0: the shape's default)");
  if (p.bottom_radius > 0) need(p.bottom_radius > p.wall, "bottom_radius", p.bottom_radius, "> wall");
  if (p.shape == "bottle") {
    need(p.neck_radius > 0 && p.neck_radius + p.wall < p.radius, "neck_radius", p.neck_radius,
         "0 < neck_radius < radius - wall");
    need(p.neck_length > 0, "neck_length", p.neck_length, "> 0");
    need(p.shoulder_length > 0, "shoulder_length", p.shoulder_length, "> 0");
    need(p.neck_length + p.shoulder_length < p.height - p.bottom, "neck_length + shoulder_length",
         p.neck_length + p.shoulder_length, "< height - bottom");
  }
  if (p.shape == "cup")
    need(p.handle_radius > 0 && p.handle_radius < 0.3 * p.height, "handle_radius",
         p.handle_radius, "0 < handle_radius < 0.3 height");
}

// Revolves a closed (r, z) polyline that starts and ends on the axis.
kernels::TriangleMesh revolve(const Profile& prof, int n) {
  kernels::TriangleMesh m;
  std::vector<int> first;  // index of each profile point's first vertex (one for a pole)
  for (const auto& q : prof) {
    first.push_back(static_cast<int>(m.vertices.size()));
    if (q.x() <= 0) {
      m.vertices.emplace_back(0, 0, q.y());
    } else {
      for (int j = 0; j < n; ++j) {
        const double a = 2 * M_PI * j / n;
        m.vertices.emplace_back(q.x() * std::cos(a), q.x() * std::sin(a), q.y());
      }
    }
  }
  for (std::size_t i = 0; i + 1 < prof.size(); ++i) {
    const bool pa = prof[i].x() <= 0, pb = prof[i + 1].x() <= 0;
    const int a = first[i], b = first[i + 1];
    for (int j = 0; j < n; ++j) {
      const int j1 = (j + 1) % n;
      if (pa && pb) continue;
      if (pa) m.triangles.push_back({a, b + j1, b + j});
      else if (pb) m.triangles.push_back({a + j, a + j1, b});
      else {
        m.triangles.push_back({a + j, a + j1, b + j1});
        m.triangles.push_back({a + j, b + j1, b + j});
      }
    }
  }
  if (m.signed_volume() < 0) m.flip();
  return m;
}

// A C-shaped closed tube in the xz plane from (xc, 0, zc - a) out to (xc + a, 0, zc) and
// back to (xc, 0, zc + a), tube radius rho, capped at both ends.
kernels::TriangleMesh handle_tube(double xc, double zc, double a, double rho, int rings, int sides) {
  kernels::TriangleMesh m;
  for (int i = 0; i <= rings; ++i) {
    const double th = -0.5 * M_PI + M_PI * i / rings;
    const Eigen::Vector3d c(xc + a * std::cos(th), 0, zc + a * std::sin(th));
    const Eigen::Vector3d n1(std::cos(th), 0, std::sin(th)), n2(0, 1, 0);
    for (int j = 0; j < sides; ++j) {
      const double ph = 2 * M_PI * j / sides;
      m.vertices.push_back(c + rho * (std::cos(ph) * n1 + std::sin(ph) * n2));
    }
  }
  for (int i = 0; i < rings; ++i)
    for (int j = 0; j < sides; ++j) {
      const int j1 = (j + 1) % sides;
      const int a0 = i * sides + j, a1 = i * sides + j1, b0 = a0 + sides, b1 = a1 + sides;
      m.triangles.push_back({a0, b0, b1});
      m.triangles.push_back({a0, b1, a1});
    }
  for (int end = 0; end < 2; ++end) {
    const int ring = end == 0 ? 0 : rings;
    const double th = -0.5 * M_PI + M_PI * ring / rings;
    const int centre = static_cast<int>(m.vertices.size());
    m.vertices.emplace_back(xc + a * std::cos(th), 0, zc + a * std::sin(th));
    for (int j = 0; j < sides; ++j) {
      const int j1 = (j + 1) % sides;
      if (end == 0) m.triangles.push_back({centre, ring * sides + j, ring * sides + j1});
      else m.triangles.push_back({centre, ring * sides + j1, ring * sides + j});
    }
  }
  if (m.signed_volume() < 0) m.flip();
  return m;
}

}  // namespace

const std::vector<std::string>& shape_names() {
  static const std::vector<std::string> names{"bottle", "cup", "glass", "bowl", "tank"};
  return names;
}

ContainerShapeParams default_shape(std::string_view shape) {
  ContainerShapeParams p;
  p.shape = std::string(shape);
  if (shape == "bottle") {
    p.height = 0.28;
    p.radius = 0.04;
    p.wall = 0.002;
    p.bottom = 0.004;
    p.neck_radius = 0.010;
    p.neck_length = 0.06;
    p.shoulder_length = 0.05;
  } else if (shape == "cup") {
    p.height = 0.10;
    p.radius = 0.04;
    p.bottom_radius = 0.036;
    p.wall = 0.003;
    p.bottom = 0.005;
  } else if (shape == "glass") {
    p.height = 0.10;
    p.radius = 0.035;
    p.bottom_radius = 0.03;
    p.wall = 0.002;
    p.bottom = 0.005;
  } else if (shape == "bowl") {
    p.height = 0.06;
    p.radius = 0.08;
    p.bottom_radius = 0.045;
    p.wall = 0.003;
    p.bottom = 0.004;
  } else if (shape == "tank") {
    p.height = 0.20;
    p.radius = 0.15;  // half the outer width of the square tank
    p.wall = 0.01;
    p.bottom = 0.01;
  } else {
    fail("unknown container shape '", shape, "'; expected one of: bottle, cup, glass, bowl, tank");
  }
  return p;
}

kernels::TriangleMesh make_container(const ContainerShapeParams& p) {
  default_shape(p.shape);  // validates the name
  check(p);
  if (p.shape == "tank") {
    // Five overlapping closed boxes: the base and four walls (their union is the tank).
    const double R = p.radius, H = p.height, w = p.wall, b = p.bottom;
    kernels::TriangleMesh m;
    auto add = [&](Eigen::Vector3d size, Eigen::Vector3d centre) {
      auto box = kernels::box_mesh(size);
      box.transform(Eigen::Isometry3d(Eigen::Translation3d(centre)));
      m.append(box);
    };
    add({2 * R - 2e-4, 2 * R - 2e-4, b}, {0, 0, 0.5 * b});  // no vertex shared with a wall
    add({w, 2 * R, H}, {R - 0.5 * w, 0, 0.5 * H});
    add({w, 2 * R, H}, {-R + 0.5 * w, 0, 0.5 * H});
    add({2 * R - 2 * w + 2e-4, w, H}, {0, R - 0.5 * w, 0.5 * H});
    add({2 * R - 2 * w + 2e-4, w, H}, {0, -R + 0.5 * w, 0.5 * H});
    return m;
  }
  const Profile o = outer_profile(p);
  const Profile in = inner_profile(p, o);
  for (const auto& q : in)
    if (!(q.x() > 0))
      fail("container '", p.shape, "': wall ", p.wall, " m leaves no cavity at z = ", q.y(),
           " m (outer radius ", q.x() + p.wall, " m); expected wall < the outer radius everywhere");
  Profile prof{{0, 0}};
  prof.insert(prof.end(), o.begin(), o.end());
  prof.insert(prof.end(), in.begin(), in.end());
  prof.push_back({0, p.bottom});
  kernels::TriangleMesh m = revolve(prof, p.segments);
  if (p.shape == "cup") {
    const double a = 0.3 * p.height;
    const double xc = radius_at(o, 0.5 * p.height) - 0.5 * p.wall;
    m.append(handle_tube(xc, 0.5 * p.height, a, p.handle_radius, 24, 12));
  }
  return m;
}

double container_cavity_volume(const ContainerShapeParams& p) {
  check(p);
  if (p.shape == "tank") {
    const double a = 2 * (p.radius - p.wall);
    return a * a * (p.height - p.bottom);
  }
  const Profile o = outer_profile(p);
  const Profile in = inner_profile(p, o);
  // The mesh's cross-section is a regular n-gon through the ring vertices.
  const double k = 0.5 * p.segments * std::sin(2 * M_PI / p.segments);
  double v = 0;
  for (std::size_t i = 0; i + 1 < in.size(); ++i) {
    const double a = in[i].x(), b = in[i + 1].x(), h = std::abs(in[i].y() - in[i + 1].y());
    v += k * h * (a * a + a * b + b * b) / 3.0;
  }
  return v;
}

}  // namespace decant::planner
