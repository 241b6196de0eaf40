#include "io/render.h"

#include <gtest/gtest.h>

#include <chrono>
#include <ctime>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <random>

#include "io/vdb_frames.h"
#include "kernels/error.h"
#include "picture_dir.h"

namespace fs = std::filesystem;
using namespace decant::io;

namespace {

using decant::test::picture_dir;

struct Mesh {
  std::vector<Vec3f> v;
  std::vector<Triangle> t;
};

// A surface of revolution about z of the profile (r, z), which starts and ends on the axis
// (r = 0): a closed mesh, as level sets need.
Mesh revolve(const std::vector<std::pair<float, float>>& profile, int seg = 40) {
  Mesh m;
  const int n = int(profile.size());
  m.v.push_back({0, 0, profile.front().second});  // pole 0
  for (int k = 1; k + 1 < n; ++k)
    for (int i = 0; i < seg; ++i) {
      const float a = 2 * std::numbers::pi_v<float> * i / seg, r = profile[k].first;
      m.v.push_back({r * std::cos(a), r * std::sin(a), profile[k].second});
    }
  const int last = int(m.v.size());
  m.v.push_back({0, 0, profile.back().second});  // pole 1
  auto ring = [&](int k, int i) { return 1 + (k - 1) * seg + (i % seg); };
  for (int i = 0; i < seg; ++i) m.t.push_back({0, ring(1, i + 1), ring(1, i)});
  for (int k = 1; k + 2 < n; ++k)
    for (int i = 0; i < seg; ++i) {
      m.t.push_back({ring(k, i), ring(k, i + 1), ring(k + 1, i + 1)});
      m.t.push_back({ring(k, i), ring(k + 1, i + 1), ring(k + 1, i)});
    }
  for (int i = 0; i < seg; ++i) m.t.push_back({last, ring(n - 2, i), ring(n - 2, i + 1)});
  return m;
}

// A cup with walls `w` thick (radius r, height h, base at the origin, z up); `neck`
// narrows the top to a bottle neck.
Mesh cup(float r, float h, bool neck, float w = 0.003f) {
  std::vector<std::pair<float, float>> outer = {{0, 0}, {r, 0}, {r, h}};
  if (neck) outer = {{0, 0}, {r, 0}, {r, 0.6f * h}, {0.35f * r, 0.82f * h}, {0.35f * r, h}};
  std::vector<std::pair<float, float>> p = outer;
  for (int k = int(outer.size()) - 1; k >= 1; --k) {  // the inside, back down, w inwards
    const float z = k == 1 ? w : outer[k].second;
    p.push_back({outer[k].first - w, z});
  }
  p.push_back({0, w});
  return revolve(p);
}

Mat4 pose_rot_y(double angle, Vec3d t) {
  const double c = std::cos(angle), s = std::sin(angle);
  return {c, 0, s, t[0], 0, 1, 0, t[1], -s, 0, c, t[2], 0, 0, 0, 1};
}

// A synthetic pour: a bottle tilted over a glass, a stream falling from its mouth along a
// parabola, liquid resting in the glass and in the bottle, and a few "robot" spheres
// holding the bottle.
struct Pour {
  Mesh glass = cup(0.04f, 0.10f, false), bottle = cup(0.035f, 0.16f, true);
  Mat4 glass_pose = kIdentityPose;
  Mat4 bottle_pose;
  std::vector<Vec3f> p;
  std::vector<float> speed;
  std::vector<RenderSphere> spheres;

  explicit Pour(int n, double tilt = 1.9) {
    bottle_pose = pose_rot_y(tilt, {-0.16, 0, 0.2});
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u(0, 1);
    const Vec3d mouth = transform_point(bottle_pose, {0, 0, 0.16});
    const int in_glass = n / 2, in_stream = n / 4, in_bottle = n - in_glass - in_stream;
    for (int i = 0; i < in_glass; ++i) {  // resting in the glass, up to 4.5 cm
      const float r = 0.037f * std::sqrt(u(rng)), a = 2 * std::numbers::pi_v<float> * u(rng);
      p.push_back({r * std::cos(a), r * std::sin(a), 0.003f + 0.045f * u(rng)});
      speed.push_back(0.05f * u(rng));
    }
    for (int i = 0; i < in_stream;) {  // falling: x(t) = x0 + vx t, z(t) = z0 - g t^2 / 2
      const double t = 0.2 * u(rng), vx = 0.15;
      const double x = mouth[0] + vx * t + 0.004 * (u(rng) - 0.5), y = 0.006 * (u(rng) - 0.5);
      const double z = mouth[2] - 0.5 * 9.81 * t * t + 0.004 * (u(rng) - 0.5);
      if (z < 0.048) continue;  // below the liquid surface in the glass: draw again
      ++i;
      p.push_back({float(x), float(y), float(z)});
      speed.push_back(float(std::hypot(vx, 9.81 * t)));
    }
    for (int i = 0; i < in_bottle; ++i) {  // liquid in the bottle's belly (its own frame)
      const float r = 0.032f * std::sqrt(u(rng)), a = 2 * std::numbers::pi_v<float> * u(rng);
      const Vec3d q = transform_point(bottle_pose, {r * std::cos(a), r * std::sin(a), 0.06 + 0.03 * u(rng)});
      p.push_back({float(q[0]), float(q[1]), float(q[2])});
      speed.push_back(0.3f * u(rng));
    }
    for (int k = 0; k < 4; ++k) {  // a gripper around the bottle
      const Vec3d c = transform_point(bottle_pose, {0, k % 2 ? 0.05 : -0.05, 0.04 + 0.03 * (k / 2)});
      spheres.push_back({{float(c[0]), float(c[1]), float(c[2])}, 0.018f});
    }
    const Vec3d wrist = transform_point(bottle_pose, {-0.07, 0, 0.07});
    spheres.push_back({{float(wrist[0]), float(wrist[1]), float(wrist[2])}, 0.035f});
  }

  RenderScene scene(float radius = 0.0018f) const {
    RenderScene s;
    s.particles = p;
    s.speed = speed;
    s.particle_radius = radius;
    s.meshes.push_back({glass.v, glass.t, glass_pose});
    s.meshes.push_back({bottle.v, bottle.t, bottle_pose, Rgba{120, 170, 130, 255}});
    s.spheres = spheres;
    return s;
  }
};

bool is_background(Rgba c, Rgba bg) { return c == bg; }

}  // namespace

TEST(Render, ParticleAtTheLookAtPointLandsAtTheCentre) {
  for (bool ortho : {false, true}) {
    Camera cam;
    cam.eye = {0.3, -1.0, 0.4};
    cam.target = {0.1, 0.2, -0.05};
    cam.orthographic = ortho;
    cam.ortho_height = 0.5;
    const std::vector<Vec3f> p = {{0.1f, 0.2f, -0.05f}};
    RenderScene s;
    s.particles = p;
    s.particle_radius = 0.004f;
    RenderOptions o;
    o.width = 320;
    o.height = 240;
    o.camera = cam;
    o.colour_bar = false;
    const Image img = render_scene(s, o);
    const auto px = project(cam, o.width, o.height, {0.1, 0.2, -0.05});
    ASSERT_TRUE(px);
    // Exactly the image centre in continuous pixel coordinates (floating point only).
    EXPECT_NEAR((*px)[0], 160.0, 1e-9);
    EXPECT_NEAR((*px)[1], 120.0, 1e-9);
    // The four pixels around the centre are ink, a pixel 20 px away is background.
    for (int dx : {-1, 0})
      for (int dy : {-1, 0}) EXPECT_FALSE(is_background(img.at(160 + dx, 120 + dy), o.background)) << ortho;
    EXPECT_TRUE(is_background(img.at(180, 120), o.background)) << ortho;
    EXPECT_TRUE(is_background(img.at(160, 100), o.background)) << ortho;
  }
}

TEST(Render, NearerOfTwoOverlappingParticlesWins) {
  Camera cam;
  cam.eye = {0, -1, 0};
  cam.target = {0, 0, 0};
  RenderOptions o;
  o.width = o.height = 64;
  o.camera = cam;
  o.colour_bar = false;
  o.speed_max = 1;
  o.supersample = 1;
  // Both on the view axis; the near one is slow (purple), the far one fast (yellow) and
  // larger on screen if it were in front. Try both orders in the array.
  for (bool near_first : {true, false}) {
    std::vector<Vec3f> p = {{0, -0.1f, 0}, {0, 0.1f, 0}};
    std::vector<float> v = {0.0f, 1.0f};
    if (!near_first) {
      std::swap(p[0], p[1]);
      std::swap(v[0], v[1]);
    }
    RenderScene s;
    s.particles = p;
    s.speed = v;
    s.particle_radius = 0.02f;
    const Image img = render_scene(s, o);
    const Rgba c = img.at(32, 32);
    // Purple-ish: blue dominates green; yellow would have g > 200.
    EXPECT_GT(c.b, c.g) << "near_first=" << near_first;
    EXPECT_LT(c.g, 100) << "near_first=" << near_first;
  }
}

TEST(Render, OpaqueMeshHidesParticlesBehindItAndNotInFront) {
  // A unit square facing the camera at y = 0; a particle behind it and one in front.
  const std::vector<Vec3f> v = {{-0.2f, 0, -0.2f}, {0.2f, 0, -0.2f}, {0.2f, 0, 0.2f}, {-0.2f, 0, 0.2f}};
  const std::vector<Triangle> t = {{0, 1, 2}, {0, 2, 3}};
  Camera cam;
  RenderOptions o;
  o.width = o.height = 100;
  o.camera = cam;
  o.colour_bar = false;
  o.supersample = 1;
  const Rgba grey{128, 128, 128, 255};
  for (float y : {0.1f, -0.1f}) {
    const std::vector<Vec3f> p = {{0, y, 0}};
    RenderScene s;
    s.particles = p;
    s.particle_radius = 0.01f;
    s.meshes.push_back({v, t, kIdentityPose, grey, 1.0f, false});
    const Image img = render_scene(s, o);
    const Rgba c = img.at(50, 50);
    const bool looks_grey = c.r == c.g && c.g == c.b;
    EXPECT_EQ(looks_grey, y > 0) << "particle at y=" << y;
  }
}

TEST(Render, FilmstripHasTheExpectedSize) {
  std::vector<Image> frames(3, Image(100, 80, Rgba{200, 0, 0, 255}));
  const std::vector<std::string> captions = {time_caption(0), time_caption(0.5), time_caption(1.25)};
  EXPECT_EQ(captions[2], "t = 1.25 s");
  const Image strip = filmstrip(frames, captions);
  const int caption_h = text_height("0", 2) + 16;
  EXPECT_EQ(strip.width(), 3 * 100 + 4 * 8);
  EXPECT_EQ(strip.height(), 80 + caption_h + 2 * 8);
  EXPECT_EQ(strip.at(8 + 50, 8 + 40), (Rgba{200, 0, 0, 255}));   // inside frame 0
  EXPECT_EQ(strip.at(8 + 100 + 4, 8 + 40), kWhite);                 // the gap
  const Image grid = filmstrip(frames, captions, 2);                // 2 columns, 2 rows
  EXPECT_EQ(grid.width(), 2 * 100 + 3 * 8);
  EXPECT_EQ(grid.height(), 2 * (80 + caption_h) + 3 * 8);
  EXPECT_THROW(filmstrip(frames, std::vector<std::string>{"one"}), decant::Error);
}

TEST(Render, DefaultCameraFramesTheScene) {
  const Pour pour(2000);
  const RenderScene s = pour.scene();
  Vec3d lo, hi;
  scene_bounds(s, lo, hi);
  const Camera cam = default_camera(lo, hi, 4.0 / 3.0);
  // Every corner of the box projects inside the image (with the 12% margin, not at the edge).
  for (int i = 0; i < 8; ++i) {
    const Vec3d c{i & 1 ? hi[0] : lo[0], i & 2 ? hi[1] : lo[1], i & 4 ? hi[2] : lo[2]};
    const auto p = project(cam, 960, 720, c);
    ASSERT_TRUE(p);
    EXPECT_GT((*p)[0], 0);
    EXPECT_LT((*p)[0], 960);
    EXPECT_GT((*p)[1], 0);
    EXPECT_LT((*p)[1], 720);
  }
  // Seen from the side and slightly above: the eye is at -y and above the centre.
  EXPECT_LT(cam.eye[1], cam.target[1]);
  EXPECT_GT(cam.eye[2], cam.target[2]);

  // fit_camera (what render_scene uses by default): every point inside, and tight: the
  // points span at least 80% of the image in width or height (the margin is 6%).
  std::vector<Vec3d> pts;
  std::vector<double> radii;
  camera_points(s, pts, radii);
  const Camera fit = fit_camera(pts, radii, 4.0 / 3.0);
  double x0 = 1e9, x1 = -1e9, y0 = 1e9, y1 = -1e9;
  const double focal = 360 / std::tan(0.5 * fit.fov_y_deg * std::numbers::pi / 180);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const auto p = project(fit, 960, 720, pts[i]);
    ASSERT_TRUE(p);
    const double r = radii[i] * focal / (*p)[2];  // a sphere's radius on screen, about
    x0 = std::min(x0, (*p)[0] - r);
    x1 = std::max(x1, (*p)[0] + r);
    y0 = std::min(y0, (*p)[1] - r);
    y1 = std::max(y1, (*p)[1] + r);
  }
  EXPECT_GE(x0, 0);
  EXPECT_LE(x1, 960);
  EXPECT_GE(y0, 0);
  EXPECT_LE(y1, 720);
  EXPECT_TRUE(x1 - x0 > 0.8 * 960 || y1 - y0 > 0.8 * 720) << x0 << ".." << x1 << " x " << y0 << ".." << y1;
  EXPECT_LT(fit.eye[1], fit.target[1]);
}

// 100k particles at 960x720 with 2x supersampling, on one thread. The limit is on CPU time
// (std::clock: not inflated by other processes on a shared machine) and is 1 s; both CPU
// and wall time are printed (about 0.2 s on an idle core).
TEST(Render, HundredThousandParticlesWellUnderASecond) {
  const Pour pour(100000);
  RenderOptions o;
  const auto t0 = std::chrono::steady_clock::now();
  const std::clock_t c0 = std::clock();
  const Image img = render_scene(pour.scene(0.0012f), o);
  const double cpu = double(std::clock() - c0) / CLOCKS_PER_SEC;
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("render of %zu particles at %dx%d: %.3f s CPU, %.3f s wall\n", pour.p.size(), o.width, o.height,
              cpu, s);
  RecordProperty("render_cpu_seconds", std::to_string(cpu));
  EXPECT_LT(cpu, 1.0);
  EXPECT_EQ(img.width(), 960);
  write_png(picture_dir() / "render_pour_100k.png", img);
}

// Pictures to look at: one frame of the synthetic pour, and a filmstrip of four tilts.
TEST(Render, WritesASyntheticPourToLookAt) {
  const Pour pour(30000);
  RenderOptions o;
  o.title = "synthetic pour";
  write_png(picture_dir() / "render_pour.png", render_scene(pour.scene(), o));

  std::vector<Image> frames;
  std::vector<std::string> captions;
  const std::vector<double> tilts = {1.2, 1.5, 1.9, 2.2};
  // A fixed camera and colour scale across frames so that they compare.
  Vec3d lo, hi;
  scene_bounds(Pour(3000, 2.2).scene(), lo, hi);
  RenderOptions f;
  f.width = 400;
  f.height = 360;
  f.camera = default_camera({lo[0], lo[1], 0.0}, {hi[0], hi[1], 0.3}, 400.0 / 360.0);
  f.speed_max = 2.0f;
  for (std::size_t i = 0; i < tilts.size(); ++i) {
    const Pour p(20000, tilts[i]);
    f.colour_bar = false;
    frames.push_back(render_scene(p.scene(), f));
    captions.push_back(time_caption(0.5 * i));
  }
  const Image legend = colour_bar(f.speed_max, f.height);
  const Image strip = filmstrip(frames, captions, 0, &legend);
  write_png(picture_dir() / "render_filmstrip.png", strip);
  EXPECT_EQ(strip.width(), 4 * 400 + 5 * 8 + legend.width() + 8);
}

// Frame files of the synthetic pour (glass and bottle as solid level sets, the gripper as
// robot spheres) for `decant render` to draw: /tmp/decant_pictures/frames. Checks that the
// solids come back as meshes near where they were put.
TEST(Render, SyntheticPourFramesRoundTripTheirSolids) {
  const fs::path dir = picture_dir() / "frames";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::vector<double> tilts = {1.2, 1.5, 1.9, 2.2};
  for (std::size_t i = 0; i < tilts.size(); ++i) {
    const Pour p(6000, tilts[i]);
    std::vector<Vec3f> vel(p.p.size());
    std::vector<std::int64_t> id(p.p.size());
    for (std::size_t k = 0; k < p.p.size(); ++k) {
      vel[k] = {0, 0, -p.speed[k]};
      id[k] = std::int64_t(k);
    }
    const std::vector<FrameSolid> solids = {{"glass", p.glass.v, p.glass.t, p.glass_pose},
                                            {"bottle", p.bottle.v, p.bottle.t, p.bottle_pose}};
    std::vector<FrameSphere> spheres;
    for (const RenderSphere& s : p.spheres) spheres.push_back({s.centre, s.radius});
    FrameData f;
    f.step = int(50 * i);
    f.time = 0.5 * i;
    f.particles = {p.p, vel, id};
    f.solids = solids;
    f.spheres = spheres;
    write_frame(frame_path(dir, f.step), f, {.voxel_size = 0.004, .solid_voxel_size = 0.002});
  }
  const Frame r = read_frame(frame_path(dir, 0), {.solid_meshes = true});
  ASSERT_EQ(r.solids.size(), 2u);
  EXPECT_EQ(r.spheres.size(), 5u);
  // The glass (radius 4 cm, height 10 cm at the origin): its mesh spans that box to within
  // one solid voxel (2 mm) plus the 1 mm chord error of a 40-sided circle.
  const FrameMesh& glass = r.solids[0].name == "glass" ? r.solids[0] : r.solids[1];
  float lo[3] = {1e9f, 1e9f, 1e9f}, hi[3] = {-1e9f, -1e9f, -1e9f};
  for (const Vec3f& q : glass.vertices)
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], q[k]);
      hi[k] = std::max(hi[k], q[k]);
    }
  EXPECT_NEAR(lo[0], -0.04f, 0.003f);
  EXPECT_NEAR(hi[0], 0.04f, 0.003f);
  EXPECT_NEAR(lo[2], 0.0f, 0.003f);
  EXPECT_NEAR(hi[2], 0.10f, 0.003f);
}
