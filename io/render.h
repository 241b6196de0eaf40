// @file render.h
// @brief A small software renderer for pictures of a pour: particles as shaded discs
//        coloured by speed (with a colour bar), containers as flat-shaded semi-transparent
//        meshes with outlines, the robot's collision spheres as shaded balls; and a
//        filmstrip that lays frames side by side with their time under each (the paper's
//        Figure 4).
//
// Input is plain data (no engine or planner types): positions as float[3] arrays, meshes as
// vertices + triangles in their own frame with a 4x4 pose. World units are metres and z
// is up (the URDF convention). Everything is drawn with a depth buffer at `supersample`
// times the output size and box-filtered down, so edges are smooth.
//
// @code
//   decant::io::RenderScene s;
//   s.particles = positions;          // std::span<const std::array<float,3>>
//   s.speed = speeds;                 // one per particle, m/s (may be empty)
//   s.particle_radius = 0.003f;
//   s.meshes.push_back({glass_vertices, glass_triangles, glass_pose});
//   decant::io::Image img = decant::io::render_scene(s, {});
//   decant::io::write_png("pour.png", img);
// @endcode
//
// Cost: O(particles x disc area) plus O(triangles x covered pixels); 100k particles at
// 960x720 take well under a second on one core (tests/io/render_test.cpp measures it).
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "io/png.h"

namespace decant::io {

using Vec3f = std::array<float, 3>;
using Vec3d = std::array<double, 3>;
// Rigid pose, row-major, column-vector convention: p_world = M * [p_local; 1]; the
// translation is in elements 3, 7, 11 and the last row is 0 0 0 1.
using Mat4 = std::array<double, 16>;
using Triangle = std::array<std::int32_t, 3>;  // indices into a vertex array

inline constexpr Mat4 kIdentityPose = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};

// Applies a pose to a point.
Vec3d transform_point(const Mat4& pose, const Vec3d& p);

struct Camera {
  Vec3d eye{0, -1, 0};
  Vec3d target{0, 0, 0};
  Vec3d up{0, 0, 1};
  double fov_y_deg = 30;     // perspective: vertical field of view
  bool orthographic = false;
  double ortho_height = 1;   // orthographic: world height (m) across the image
};

// Looks at the box [lo, hi] from the side (from -y, 20 degrees to the left of it and 20
// degrees above), far enough that the whole box fits an image of the given aspect
// (width / height) with a margin.
Camera default_camera(const Vec3d& lo, const Vec3d& hi, double aspect);

// Pixel position (x right, y down; (0,0) is the top-left corner of the top-left pixel)
// and view depth (m along the view direction) of a world point in a width x height image;
// nullopt if it is behind the camera.
std::optional<std::array<double, 3>> project(const Camera& cam, int width, int height,
                                             const Vec3d& world);

struct RenderMesh {
  std::span<const Vec3f> vertices{};      // in the mesh's own frame
  std::span<const Triangle> triangles{};
  Mat4 pose = kIdentityPose;              // own frame -> world
  Rgba colour{150, 175, 200, 255};
  float opacity = 0.3f;                   // < 1: drawn over the particles, see-through
  bool outline = true;                    // draw silhouette, rim and crease edges
  float crease_deg = 35;                  // edges between faces bent more are drawn
};

struct RenderSphere {
  Vec3f centre;
  float radius;
};

struct RenderScene {
  std::span<const Vec3f> particles;
  std::span<const float> speed;           // per particle (m/s) or empty (one colour)
  float particle_radius = 0.004f;         // m; at least ~0.7 px is always drawn
  std::vector<RenderMesh> meshes;
  std::span<const RenderSphere> spheres;  // the robot's collision spheres
  Rgba sphere_colour{225, 140, 70, 255};
};

struct RenderOptions {
  int width = 960, height = 720;
  std::optional<Camera> camera;   // default: fit_camera_beside the colour bar, to camera_points
  float speed_max = 0;            // top of the colour map (m/s); 0: the scene's maximum
  bool colour_bar = true;
  std::string title;              // drawn at the top-left when not empty
  int supersample = 2;
  Rgba background{252, 252, 252, 255};
};

// The same view direction, fitted to points rather than a box: the target is moved to the
// middle of what is seen and the distance is the least that shows every point (spheres:
// centre and radius) with a 6% margin. Tighter than the box fit for real scenes.
Camera fit_camera(std::span<const Vec3d> points, std::span<const double> radii, double aspect);

// fit_camera for a width x height picture whose rightmost `reserve_right` columns and top
// `reserve_top` rows are kept free (colour bar, title): the scene is fitted to the rest and
// centred in it.
Camera fit_camera_beside(std::span<const Vec3d> points, std::span<const double> radii, int width, int height,
                         int reserve_right, int reserve_top = 0);
// The columns render_scene's colour bar takes at the right edge, the rows its title takes.
int colour_bar_room();
int title_room();

// Points worth fitting a camera to: every mesh vertex at its pose, every sphere, and up to
// `max_particles` particles (evenly strided). Appends to `points` / `radii`.
void camera_points(const RenderScene& scene, std::vector<Vec3d>& points, std::vector<double>& radii,
                   std::size_t max_particles = 20000);

// The colour map (viridis) at t in [0, 1] (clamped).
Rgba speed_colour(float t);

// The box holding particles, mesh vertices at their poses and spheres; lo > hi if empty.
void scene_bounds(const RenderScene& scene, Vec3d& lo, Vec3d& hi);

Image render_scene(const RenderScene& scene, const RenderOptions& options);

// Frames side by side (`columns` per row, 0: all in one row) with captions[i] centred
// under frame i; frames may differ in size (each cell is the largest). captions may be
// empty or have one entry per frame.
// `legend` (e.g. colour_bar), if given, is placed to the right of the frames.
Image filmstrip(std::span<const Image> frames, std::span<const std::string> captions,
                int columns = 0, const Image* legend = nullptr);

// The speed colour bar (as render_scene draws it) on its own, about `height` pixels tall:
// one legend for a filmstrip whose frames share `speed_max`.
Image colour_bar(float speed_max, int height);

// "t = 1.25 s"
std::string time_caption(double seconds);

}  // namespace decant::io
