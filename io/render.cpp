#include "io/render.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <numbers>

#include "kernels/error.h"

namespace decant::io {

namespace {

Vec3d sub(const Vec3d& a, const Vec3d& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec3d add(const Vec3d& a, const Vec3d& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
Vec3d mul(const Vec3d& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }
double dot(const Vec3d& a, const Vec3d& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec3d cross(const Vec3d& a, const Vec3d& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
Vec3d normalized(const Vec3d& a) {
  const double n = std::sqrt(dot(a, a));
  return n > 0 ? mul(a, 1 / n) : Vec3d{0, 0, 0};
}
Vec3d to_d(const Vec3f& a) { return {a[0], a[1], a[2]}; }

// The camera as a view basis and a projection; the one place both project() and the
// rasterizer take their numbers from.
struct View {
  Vec3d eye, right, up, fwd;
  bool ortho;
  double focal;  // pixels per (world unit / depth) or, orthographic, pixels per world unit
  double cx, cy;

  View(const Camera& c, int w, int h) {
    eye = c.eye;
    fwd = normalized(sub(c.target, c.eye));
    DECANT_CHECK(dot(fwd, fwd) > 0, "camera eye and target coincide");
    right = normalized(cross(fwd, c.up));
    DECANT_CHECK(dot(right, right) > 0, "camera up is parallel to its view direction");
    up = cross(right, fwd);
    ortho = c.orthographic;
    if (ortho) {
      DECANT_CHECK(c.ortho_height > 0, "orthographic camera height must be > 0, got ", c.ortho_height);
      focal = h / c.ortho_height;
    } else {
      DECANT_CHECK(c.fov_y_deg > 0 && c.fov_y_deg < 179, "camera field of view must be in (0, 179) deg, got ",
                   c.fov_y_deg);
      focal = 0.5 * h / std::tan(0.5 * c.fov_y_deg * std::numbers::pi / 180);
    }
    cx = 0.5 * w;
    cy = 0.5 * h;
  }
  // Camera coordinates: x right, y up, z depth along the view.
  Vec3d to_camera(const Vec3d& p) const {
    const Vec3d d = sub(p, eye);
    return {dot(d, right), dot(d, up), dot(d, fwd)};
  }
  // Pixels per world unit at depth z.
  double scale(double z) const { return ortho ? focal : focal / z; }
  bool visible(double z) const { return ortho || z > 1e-4; }
};

constexpr std::array<std::array<float, 3>, 9> kViridis = {{{68, 1, 84},
                                                            {71, 44, 122},
                                                            {59, 81, 139},
                                                            {44, 113, 142},
                                                            {33, 144, 141},
                                                            {39, 173, 129},
                                                            {92, 200, 99},
                                                            {170, 220, 50},
                                                            {253, 231, 37}}};

// Light in camera coordinates: from the upper left, towards the viewer.
const Vec3d kLight = normalized({-0.45, 0.6, -0.65});

struct Buffers {
  int w, h;
  Image colour;
  std::vector<float> depth;
  Buffers(int w_, int h_, Rgba bg) : w(w_), h(h_), colour(w_, h_, bg), depth(std::size_t(w_) * h_, INFINITY) {}
  float& z(int x, int y) { return depth[std::size_t(y) * w + x]; }
};

Rgba shade(Rgba c, double k, double spec) {
  auto ch = [&](std::uint8_t v) {
    return static_cast<std::uint8_t>(std::clamp(v * k + 255 * spec, 0.0, 255.0));
  };
  return {ch(c.r), ch(c.g), ch(c.b), 255};
}

// A ball (particle or robot sphere) as a depth-correct shaded disc.
void splat_ball(Buffers& b, const View& v, const Vec3d& centre, double radius, Rgba colour,
                double min_px) {
  const Vec3d c = v.to_camera(centre);
  if (!v.visible(c[2] - radius)) return;
  const double s = v.scale(c[2]);
  const double sx = v.cx + s * c[0], sy = v.cy - s * c[1];
  const double r = std::max(radius * s, min_px);
  const int x0 = std::max(0, static_cast<int>(std::floor(sx - r)));
  const int x1 = std::min(b.w - 1, static_cast<int>(std::ceil(sx + r)));
  const int y0 = std::max(0, static_cast<int>(std::floor(sy - r)));
  const int y1 = std::min(b.h - 1, static_cast<int>(std::ceil(sy + r)));
  const double inv_r = 1 / r;
  for (int y = y0; y <= y1; ++y) {
    const double ny = -(y + 0.5 - sy) * inv_r;
    for (int x = x0; x <= x1; ++x) {
      const double nx = (x + 0.5 - sx) * inv_r;
      const double q = 1 - nx * nx - ny * ny;
      if (q < 0) continue;
      const double nz = std::sqrt(q);  // towards the viewer
      const float depth = static_cast<float>(c[2] - nz * radius);
      float& zb = b.z(x, y);
      if (depth >= zb) continue;
      zb = depth;
      // Normal in camera coordinates (z towards the camera is -z of the view).
      const double ndl = std::max(0.0, nx * kLight[0] + ny * kLight[1] - nz * kLight[2]);
      // Blinn specular with the half vector of light and view (0,0,-1).
      const Vec3d hv = normalized({kLight[0], kLight[1], kLight[2] - 1});
      const double ndh = std::max(0.0, nx * hv[0] + ny * hv[1] - nz * hv[2]);
      const double spec = 0.35 * std::pow(ndh, 24);
      b.colour.set(x, y, shade(colour, 0.38 + 0.62 * ndl, spec));
    }
  }
}

struct ScreenVertex {
  double x, y, z;  // pixels and view depth
  bool ok;
};

ScreenVertex to_screen(const View& v, const Vec3d& world) {
  const Vec3d c = v.to_camera(world);
  if (!v.visible(c[2])) return {0, 0, 0, false};
  const double s = v.scale(c[2]);
  return {v.cx + s * c[0], v.cy - s * c[1], c[2], true};
}

// Rasterizes one triangle; depth is interpolated as 1/z (perspective-correct) or z.
template <class Fragment>
void raster_triangle(const Buffers& b, const View& v, const ScreenVertex& a, const ScreenVertex& p,
                     const ScreenVertex& q, Fragment&& frag) {
  const double area = (p.x - a.x) * (q.y - a.y) - (p.y - a.y) * (q.x - a.x);
  if (std::abs(area) < 1e-12) return;
  const int x0 = std::max(0, static_cast<int>(std::floor(std::min({a.x, p.x, q.x}))));
  const int x1 = std::min(b.w - 1, static_cast<int>(std::ceil(std::max({a.x, p.x, q.x}))));
  const int y0 = std::max(0, static_cast<int>(std::floor(std::min({a.y, p.y, q.y}))));
  const int y1 = std::min(b.h - 1, static_cast<int>(std::ceil(std::max({a.y, p.y, q.y}))));
  const double za = v.ortho ? a.z : 1 / a.z, zp = v.ortho ? p.z : 1 / p.z, zq = v.ortho ? q.z : 1 / q.z;
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) {
      const double px = x + 0.5, py = y + 0.5;
      const double w0 = ((p.x - px) * (q.y - py) - (p.y - py) * (q.x - px)) / area;
      const double w1 = ((q.x - px) * (a.y - py) - (q.y - py) * (a.x - px)) / area;
      const double w2 = 1 - w0 - w1;
      if (w0 < 0 || w1 < 0 || w2 < 0) continue;
      const double zi = w0 * za + w1 * zp + w2 * zq;
      frag(x, y, static_cast<float>(v.ortho ? zi : 1 / zi));
    }
}

struct MeshWorld {
  std::vector<Vec3d> world;
  std::vector<ScreenVertex> screen;
  std::vector<Vec3d> normal;  // per triangle, world
};

MeshWorld prepare(const RenderMesh& m, const View& v) {
  MeshWorld out;
  out.world.reserve(m.vertices.size());
  for (const Vec3f& p : m.vertices) out.world.push_back(transform_point(m.pose, to_d(p)));
  out.screen.reserve(out.world.size());
  for (const Vec3d& p : out.world) out.screen.push_back(to_screen(v, p));
  out.normal.reserve(m.triangles.size());
  const auto n = static_cast<std::int64_t>(m.vertices.size());
  for (const Triangle& t : m.triangles) {
    for (int k = 0; k < 3; ++k)
      DECANT_CHECK(t[k] >= 0 && t[k] < n, "mesh triangle index ", t[k], " is outside its ", n, " vertices");
    out.normal.push_back(normalized(cross(sub(out.world[t[1]], out.world[t[0]]),
                                          sub(out.world[t[2]], out.world[t[0]]))));
  }
  return out;
}

double face_light(const View& v, const Vec3d& n_world) {
  const Vec3d n{dot(n_world, v.right), dot(n_world, v.up), dot(n_world, v.fwd)};
  return 0.5 + 0.5 * std::abs(n[0] * kLight[0] + n[1] * kLight[1] + n[2] * kLight[2]);
}

void draw_mesh_faces(Buffers& b, const View& v, const RenderMesh& m, const MeshWorld& mw) {
  const bool opaque = m.opacity >= 0.999f;
  for (std::size_t i = 0; i < m.triangles.size(); ++i) {
    const Triangle& t = m.triangles[i];
    const ScreenVertex &a = mw.screen[t[0]], &p = mw.screen[t[1]], &q = mw.screen[t[2]];
    if (!a.ok || !p.ok || !q.ok) continue;  // crosses the camera plane: skipped
    const Rgba c = shade(m.colour, face_light(v, mw.normal[i]), 0);
    raster_triangle(b, v, a, p, q, [&](int x, int y, float z) {
      float& zb = b.z(x, y);
      if (z >= zb) return;
      if (opaque) {
        zb = z;
        b.colour.set(x, y, c);
      } else {
        b.colour.blend(x, y, c, m.opacity);
      }
    });
  }
}

// Boundary edges, creases (> 35 degrees) and silhouettes, depth-tested against what is
// opaque so that liquid in front hides them.
void draw_mesh_outline(Buffers& b, const View& v, const RenderMesh& m, const MeshWorld& mw,
                       double width_px) {
  std::map<std::pair<int, int>, std::vector<int>> edges;
  for (std::size_t i = 0; i < m.triangles.size(); ++i)
    for (int k = 0; k < 3; ++k) {
      int a = m.triangles[i][k], c = m.triangles[i][(k + 1) % 3];
      if (a > c) std::swap(a, c);
      edges[{a, c}].push_back(static_cast<int>(i));
    }
  const Rgba ink = shade(m.colour, 0.45, 0);
  const double cos_crease = std::cos(m.crease_deg * std::numbers::pi / 180);
  for (const auto& [e, faces] : edges) {
    bool draw = faces.size() != 2;
    if (!draw) {
      const Vec3d& n0 = mw.normal[faces[0]];
      const Vec3d& n1 = mw.normal[faces[1]];
      if (dot(n0, n1) < cos_crease) draw = true;
      const Vec3d mid = mul(add(mw.world[e.first], mw.world[e.second]), 0.5);
      const Vec3d view = v.ortho ? v.fwd : sub(mid, v.eye);
      if ((dot(n0, view) < 0) != (dot(n1, view) < 0)) draw = true;  // silhouette
    }
    if (!draw) continue;
    const ScreenVertex &a = mw.screen[e.first], &c = mw.screen[e.second];
    if (!a.ok || !c.ok) continue;
    const double len = std::hypot(c.x - a.x, c.y - a.y);
    const int n = std::max(1, static_cast<int>(std::ceil(len)));
    const int r = std::max(0, static_cast<int>(std::lround(width_px / 2 - 0.5)));
    for (int k = 0; k <= n; ++k) {
      const double t = static_cast<double>(k) / n;
      const double x = a.x + t * (c.x - a.x), y = a.y + t * (c.y - a.y);
      const double z = v.ortho ? a.z + t * (c.z - a.z) : 1 / ((1 - t) / a.z + t / c.z);
      for (int dy = -r; dy <= r; ++dy)
        for (int dx = -r; dx <= r; ++dx) {
          const int px = static_cast<int>(std::floor(x)) + dx, py = static_cast<int>(std::floor(y)) + dy;
          if (px < 0 || py < 0 || px >= b.w || py >= b.h) continue;
          if (z > b.z(px, py) * 1.002f + 1e-4f) continue;
          b.colour.set(px, py, ink);
        }
    }
  }
}

// Ticks at multiples of 1, 2 or 5 x 10^k, at most ~5 of them up to vmax.
void draw_colour_bar_at(Image& img, int bx, int by, int bar_h, float vmax) {
  const int scale = 2;
  const int bar_w = 18;
  const int th = text_height("0", scale);
  const std::string title = "speed (m/s)";
  const double raw = vmax / 4.0, mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double step = (raw / mag < 1.5 ? 1 : raw / mag < 3 ? 2 : raw / mag < 7 ? 5 : 10) * mag;
  const int decimals = std::max(0, -static_cast<int>(std::floor(std::log10(step) + 1e-9)));
  const int label_w = text_width("00.000", scale);
  const int box_w = std::max(text_width(title, scale), bar_w + 10 + label_w) + 16;
  const int box_h = th + 12 + bar_h + th / 2 + 14;
  img.fill_rect(bx, by, bx + box_w, by + box_h, Rgba{255, 255, 255, 220});
  img.draw_rect(bx, by, bx + box_w, by + box_h, Rgba{170, 170, 170, 255});
  img.draw_text(bx + 8, by + 8, title, kBlack, scale);
  const int x0 = bx + 10, y0 = by + th + 18;
  for (int j = 0; j < bar_h; ++j) {
    const Rgba c = speed_colour(1.0f - static_cast<float>(j) / (bar_h - 1));
    img.fill_rect(x0, y0 + j, x0 + bar_w, y0 + j + 1, c);
  }
  img.draw_rect(x0 - 1, y0 - 1, x0 + bar_w + 1, y0 + bar_h + 1, Rgba{60, 60, 60, 255});
  for (int k = 0; k * step <= vmax * (1 + 1e-6); ++k) {
    const double val = k * step;
    const int y = y0 + static_cast<int>(std::lround((bar_h - 1) * (1 - val / vmax)));
    img.fill_rect(x0 + bar_w, y, x0 + bar_w + 5, y + 1, kBlack);
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.*f", decimals, val);
    img.draw_text(x0 + bar_w + 9, y - th / 2, buf, kBlack, scale);
  }
}

int colour_bar_width() {
  return std::max(text_width("speed (m/s)", 2), 18 + 10 + text_width("00.000", 2)) + 16;
}

}  // namespace

Vec3d transform_point(const Mat4& m, const Vec3d& p) {
  return {m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3], m[4] * p[0] + m[5] * p[1] + m[6] * p[2] + m[7],
          m[8] * p[0] + m[9] * p[1] + m[10] * p[2] + m[11]};
}

Camera default_camera(const Vec3d& lo, const Vec3d& hi, double aspect) {
  Camera cam;
  Vec3d l = lo, h = hi;
  for (int k = 0; k < 3; ++k)
    if (!(l[k] <= h[k])) {  // empty or NaN: a unit box at the origin
      l = {-0.5, -0.5, -0.5};
      h = {0.5, 0.5, 0.5};
      break;
    }
  const Vec3d centre = mul(add(l, h), 0.5);
  const double az = -20 * std::numbers::pi / 180, el = 20 * std::numbers::pi / 180;
  // From -y, turned 20 degrees towards -x, raised 20 degrees.
  const Vec3d dir = normalized({std::sin(az) * std::cos(el), -std::cos(az) * std::cos(el), std::sin(el)});
  cam.target = centre;
  const double ty = std::tan(0.5 * cam.fov_y_deg * std::numbers::pi / 180), tx = ty * aspect;
  // Basis of a view along -dir; the distance that puts every corner inside the frustum.
  const Vec3d fwd = mul(dir, -1);
  const Vec3d right = normalized(cross(fwd, cam.up)), up = cross(right, fwd);
  double dist = 1e-3;
  for (int i = 0; i < 8; ++i) {
    const Vec3d c{i & 1 ? h[0] : l[0], i & 2 ? h[1] : l[1], i & 4 ? h[2] : l[2]};
    const Vec3d d = sub(c, centre);
    const double x = dot(d, right), y = dot(d, up), z = dot(d, fwd);
    dist = std::max({dist, z + std::abs(x) / tx, z + std::abs(y) / ty});
  }
  dist = std::max(dist * 1.12, 1e-2);
  cam.eye = add(centre, mul(dir, dist));
  cam.ortho_height = 2.24 * dist * ty;  // the same framing if switched to orthographic
  return cam;
}

Camera fit_camera(std::span<const Vec3d> points, std::span<const double> radii, double aspect) {
  DECANT_CHECK(radii.empty() || radii.size() == points.size(), "fit_camera: ", radii.size(), " radii for ",
               points.size(), " points");
  Vec3d lo{INFINITY, INFINITY, INFINITY}, hi{-INFINITY, -INFINITY, -INFINITY};
  for (std::size_t i = 0; i < points.size(); ++i)
    for (int k = 0; k < 3; ++k) {
      const double r = radii.empty() ? 0 : radii[i];
      lo[k] = std::min(lo[k], points[i][k] - r);
      hi[k] = std::max(hi[k], points[i][k] + r);
    }
  Camera cam = default_camera(lo, hi, aspect);  // direction, field of view; empty: unit box
  if (points.empty()) return cam;
  const Vec3d fwd = normalized(sub(cam.target, cam.eye));
  const Vec3d right = normalized(cross(fwd, cam.up)), up = cross(right, fwd);
  const Vec3d c = cam.target;
  double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Vec3d d = sub(points[i], c);
    const double r = radii.empty() ? 0 : radii[i];
    x0 = std::min(x0, dot(d, right) - r);
    x1 = std::max(x1, dot(d, right) + r);
    y0 = std::min(y0, dot(d, up) - r);
    y1 = std::max(y1, dot(d, up) + r);
  }
  const Vec3d target = add(c, add(mul(right, 0.5 * (x0 + x1)), mul(up, 0.5 * (y0 + y1))));
  const double ty = std::tan(0.5 * cam.fov_y_deg * std::numbers::pi / 180), tx = ty * aspect;
  double dist = 1e-3;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Vec3d d = sub(points[i], target);
    const double r = radii.empty() ? 0 : radii[i];
    const double x = std::abs(dot(d, right)) + r, y = std::abs(dot(d, up)) + r, z = dot(d, fwd) - r;
    dist = std::max({dist, z + x / tx, z + y / ty});
  }
  dist = std::max(dist * 1.06, 1e-2);
  cam.target = target;
  cam.eye = sub(target, mul(fwd, dist));
  cam.ortho_height = 2.12 * dist * ty;
  return cam;
}

int colour_bar_room() { return colour_bar_width() + 20; }
int title_room() { return 12 + text_height("0", 2) + 8; }

Camera fit_camera_beside(std::span<const Vec3d> points, std::span<const double> radii, int width, int height,
                         int reserve_right, int reserve_top) {
  DECANT_CHECK(reserve_right >= 0 && reserve_right < width / 2 && reserve_top >= 0 && reserve_top < height / 2,
               "fit_camera_beside: cannot keep ", reserve_right, " of ", width, " columns and ", reserve_top, " of ",
               height, " rows free");
  const int w = width - reserve_right, h = height - reserve_top;
  Camera cam = fit_camera(points, radii, static_cast<double>(w) / h);
  // Fitted to the full height; step back so that it fills h of the `height` rows.
  const Vec3d fwd = normalized(sub(cam.target, cam.eye));
  const Vec3d right = normalized(cross(fwd, cam.up)), up = cross(right, fwd);
  const double k = static_cast<double>(height) / h;
  double dist = std::sqrt(dot(sub(cam.target, cam.eye), sub(cam.target, cam.eye)));
  if (cam.orthographic) {
    cam.ortho_height *= k;
  } else {
    dist *= k;
    cam.eye = sub(cam.target, mul(fwd, dist));
    cam.ortho_height *= k;
  }
  // Then move eye and target so that the view is centred in the free part.
  const double per_px = cam.orthographic
                            ? cam.ortho_height / height
                            : dist * 2 * std::tan(0.5 * cam.fov_y_deg * std::numbers::pi / 180) / height;
  const Vec3d shift = add(mul(right, 0.5 * reserve_right * per_px), mul(up, 0.5 * reserve_top * per_px));
  cam.eye = add(cam.eye, shift);
  cam.target = add(cam.target, shift);
  return cam;
}

void camera_points(const RenderScene& s, std::vector<Vec3d>& points, std::vector<double>& radii,
                   std::size_t max_particles) {
  const std::size_t stride = std::max<std::size_t>(1, s.particles.size() / std::max<std::size_t>(1, max_particles));
  for (std::size_t i = 0; i < s.particles.size(); i += stride) {
    points.push_back(to_d(s.particles[i]));
    radii.push_back(s.particle_radius);
  }
  for (const RenderMesh& m : s.meshes)
    for (const Vec3f& p : m.vertices) {
      points.push_back(transform_point(m.pose, to_d(p)));
      radii.push_back(0);
    }
  for (const RenderSphere& sp : s.spheres) {
    points.push_back(to_d(sp.centre));
    radii.push_back(sp.radius);
  }
}

std::optional<std::array<double, 3>> project(const Camera& cam, int width, int height, const Vec3d& world) {
  const View v(cam, width, height);
  const ScreenVertex s = to_screen(v, world);
  if (!s.ok) return std::nullopt;
  return std::array<double, 3>{s.x, s.y, s.z};
}

Rgba speed_colour(float t) {
  if (!(t >= 0)) t = 0;  // NaN too
  t = std::min(t, 1.0f) * (kViridis.size() - 1);
  const int i = std::min(static_cast<int>(t), static_cast<int>(kViridis.size()) - 2);
  const float f = t - i;
  auto ch = [&](int k) {
    return static_cast<std::uint8_t>(std::lround(kViridis[i][k] + f * (kViridis[i + 1][k] - kViridis[i][k])));
  };
  return {ch(0), ch(1), ch(2), 255};
}

void scene_bounds(const RenderScene& s, Vec3d& lo, Vec3d& hi) {
  const double inf = std::numeric_limits<double>::infinity();
  lo = {inf, inf, inf};
  hi = {-inf, -inf, -inf};
  auto grow = [&](const Vec3d& p, double r) {
    for (int k = 0; k < 3; ++k) {
      if (!std::isfinite(p[k])) return;
    }
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], p[k] - r);
      hi[k] = std::max(hi[k], p[k] + r);
    }
  };
  for (const Vec3f& p : s.particles) grow(to_d(p), s.particle_radius);
  for (const RenderMesh& m : s.meshes)
    for (const Vec3f& p : m.vertices) grow(transform_point(m.pose, to_d(p)), 0);
  for (const RenderSphere& sp : s.spheres) grow(to_d(sp.centre), sp.radius);
}

Image render_scene(const RenderScene& s, const RenderOptions& o) {
  DECANT_CHECK(o.width >= 16 && o.height >= 16 && o.width <= 8192 && o.height <= 8192, "render size ",
               o.width, "x", o.height, " is outside 16..8192");
  DECANT_CHECK(o.supersample >= 1 && o.supersample <= 4, "supersample must be 1..4, got ", o.supersample);
  DECANT_CHECK(s.speed.empty() || s.speed.size() == s.particles.size(), "render: ", s.speed.size(),
               " speeds given for ", s.particles.size(), " particles (give one per particle or none)");
  const int ss = o.supersample, W = o.width * ss, H = o.height * ss;
  Camera cam;
  if (o.camera) {
    cam = *o.camera;
  } else {
    std::vector<Vec3d> pts;
    std::vector<double> radii;
    camera_points(s, pts, radii);
    const bool bar = o.colour_bar && !s.speed.empty();
    cam = fit_camera_beside(pts, radii, o.width, o.height, bar ? std::min(colour_bar_room(), o.width / 2 - 1) : 0,
                            o.title.empty() ? 0 : std::min(title_room(), o.height / 2 - 1));
  }
  const View v(cam, W, H);
  Buffers b(W, H, o.background);

  float vmax = o.speed_max;
  if (!(vmax > 0)) {
    vmax = 0;
    for (float sp : s.speed)
      if (std::isfinite(sp)) vmax = std::max(vmax, sp);
    if (!(vmax > 0)) vmax = 1;
  }

  std::vector<MeshWorld> mw;
  mw.reserve(s.meshes.size());
  for (const RenderMesh& m : s.meshes) mw.push_back(prepare(m, v));
  // Opaque first (depth written), then see-through meshes and outlines over them.
  for (std::size_t i = 0; i < s.meshes.size(); ++i)
    if (s.meshes[i].opacity >= 0.999f) draw_mesh_faces(b, v, s.meshes[i], mw[i]);
  for (const RenderSphere& sp : s.spheres) splat_ball(b, v, to_d(sp.centre), sp.radius, s.sphere_colour, ss);
  const Rgba plain{60, 120, 200, 255};
  for (std::size_t i = 0; i < s.particles.size(); ++i) {
    const Rgba c = s.speed.empty() ? plain : speed_colour(s.speed[i] / vmax);
    splat_ball(b, v, to_d(s.particles[i]), s.particle_radius, c, 0.7 * ss);
  }
  for (std::size_t i = 0; i < s.meshes.size(); ++i)
    if (s.meshes[i].opacity < 0.999f) draw_mesh_faces(b, v, s.meshes[i], mw[i]);
  for (std::size_t i = 0; i < s.meshes.size(); ++i)
    if (s.meshes[i].outline) draw_mesh_outline(b, v, s.meshes[i], mw[i], 1.5 * ss);

  Image img = b.colour.downsampled(ss);
  if (o.colour_bar && !s.speed.empty())
    // Below the title's rows when there is a title: a long title then never runs under it.
    draw_colour_bar_at(img, img.width() - colour_bar_width() - 10, o.title.empty() ? 10 : title_room(),
                       std::max(80, img.height() * 2 / 5), vmax);
  if (!o.title.empty()) img.draw_text(12, 12, o.title, kBlack, 2);
  return img;
}

Image colour_bar(float speed_max, int height) {
  DECANT_CHECK(speed_max > 0 && std::isfinite(speed_max), "colour bar: speed_max must be > 0, got ", speed_max);
  const int th = text_height("0", 2);
  const int bar_h = std::max(60, height - (th + 12 + th / 2 + 14) - 20);
  Image img(colour_bar_width() + 20, std::max(height, bar_h + th * 2 + 46), kWhite);
  draw_colour_bar_at(img, 10, 10, bar_h, speed_max);
  return img;
}

Image filmstrip(std::span<const Image> frames, std::span<const std::string> captions, int columns,
                const Image* legend) {
  DECANT_CHECK(!frames.empty(), "filmstrip needs at least one frame");
  DECANT_CHECK(captions.empty() || captions.size() == frames.size(), "filmstrip: ", captions.size(),
               " captions for ", frames.size(), " frames (give one per frame or none)");
  const int n = static_cast<int>(frames.size());
  const int cols = columns > 0 ? std::min(columns, n) : n;
  const int rows = (n + cols - 1) / cols;
  int cw = 0, ch = 0;
  for (const Image& f : frames) {
    cw = std::max(cw, f.width());
    ch = std::max(ch, f.height());
  }
  const int scale = 2, gap = 8;
  const int caption_h = captions.empty() ? 0 : text_height("0", scale) + 16;
  const int lw = legend ? legend->width() + gap : 0;
  const int W = cols * cw + (cols + 1) * gap + lw;
  const int H = std::max(rows * (ch + caption_h) + (rows + 1) * gap, legend ? legend->height() + 2 * gap : 0);
  Image out(W, H, kWhite);
  for (int i = 0; i < n; ++i) {
    const int x = gap + (i % cols) * (cw + gap), y = gap + (i / cols) * (ch + caption_h + gap);
    out.paste(frames[i], x + (cw - frames[i].width()) / 2, y);
    if (!captions.empty())
      out.draw_text(x + cw / 2, y + ch + 8, captions[i], kBlack, scale, TextAlign::centre);
  }
  if (legend) out.paste(*legend, W - lw, gap);
  return out;
}

std::string time_caption(double seconds) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "t = %.2f s", seconds);
  return buf;
}

}  // namespace decant::io
