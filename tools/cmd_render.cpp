// `decant render DIR`: pictures of the frames a pass wrote (io/vdb_frames.h): one PNG per
// chosen frame and a filmstrip of a few of them with their times (the paper's Figure 4).
//
// Every picture of one run shares one camera (fitted to the union of the chosen frames'
// particles, solids and robot spheres) and one colour scale, so that frames compare.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "io/atomic_file.h"
#include "io/png.h"
#include "io/render.h"
#include "io/vdb_frames.h"
#include "kernels/error.h"
#include "tools/cli.h"

namespace decant::cli {

namespace {

struct RenderArgs {
  std::string dir;
  std::string frames;      // comma-separated steps
  int every = 0;
  std::string out;         // default: DIR
  std::string strip;       // default: OUT/filmstrip.png
  int strip_count = 6;
  int width = 960, height = 720;
  float speed_max = 0;
  float radius = 0;
};

std::vector<io::FrameFile> choose(const std::vector<io::FrameFile>& all, const RenderArgs& a) {
  if (!a.frames.empty()) {
    std::vector<io::FrameFile> out;
    std::stringstream ss(a.frames);
    std::string item;
    while (std::getline(ss, item, ',')) {
      int step = 0;
      try {
        std::size_t used = 0;
        step = std::stoi(item, &used);
        if (used != item.size()) throw std::invalid_argument(item);
      } catch (const std::exception&) {
        fail("--frames: '", item, "' is not a step number (expected e.g. --frames 0,100,200)");
      }
      auto it = std::find_if(all.begin(), all.end(), [&](const io::FrameFile& f) { return f.step == step; });
      if (it == all.end()) fail("--frames: no frame file for step ", step, " (", io::frame_path(a.dir, step).string(), ")");
      out.push_back(*it);
    }
    return out;
  }
  if (a.every > 1) {
    std::vector<io::FrameFile> out;
    for (std::size_t i = 0; i < all.size(); i += static_cast<std::size_t>(a.every)) out.push_back(all[i]);
    return out;
  }
  return all;
}

// The speed below which 99.9% of the particles are (a lone splash does not wash out the
// colour scale).
float high_speed(const std::vector<float>& speeds) {
  if (speeds.empty()) return 0;
  std::vector<float> s = speeds;
  const std::size_t k = std::min(s.size() - 1, static_cast<std::size_t>(0.999 * s.size()));
  std::nth_element(s.begin(), s.begin() + static_cast<std::ptrdiff_t>(k), s.end());
  return s[k];
}

std::vector<float> speeds_of(const io::Frame& f) {
  std::vector<float> s(f.velocity.size());
  for (std::size_t i = 0; i < s.size(); ++i)
    s[i] = std::sqrt(f.velocity[i][0] * f.velocity[i][0] + f.velocity[i][1] * f.velocity[i][1] +
                     f.velocity[i][2] * f.velocity[i][2]);
  return s;
}

constexpr io::Rgba kSolidColours[] = {{150, 175, 200, 255}, {120, 170, 130, 255}, {190, 160, 120, 255},
                                      {170, 140, 190, 255}};

struct Picture {
  io::Image image;
  double time;
};

class Renderer {
 public:
  Renderer(float vmax, float radius) : vmax_(vmax), radius_(radius) {}

  io::Image draw(const io::Frame& f, const std::vector<float>& speed, int w, int h, bool bar,
                 const std::string& title, const io::Camera& cam) const {
    std::vector<io::RenderSphere> spheres;
    for (const io::FrameSphere& s : f.spheres) spheres.push_back({s.centre, s.radius});
    io::RenderScene scene;
    scene.particles = f.position;
    scene.speed = speed;
    scene.particle_radius = radius_ > 0 ? radius_ : f.voxel_size > 0 ? float(0.3 * f.voxel_size) : 0.002f;
    for (std::size_t i = 0; i < f.solids.size(); ++i)
      scene.meshes.push_back({f.solids[i].vertices, f.solids[i].triangles, io::kIdentityPose,
                              kSolidColours[i % std::size(kSolidColours)], 0.3f, true,
                              /*crease_deg=*/70});  // level-set meshes: only real creases
    scene.spheres = spheres;
    io::RenderOptions o;
    o.width = w;
    o.height = h;
    o.camera = cam;
    o.speed_max = vmax_;
    o.colour_bar = bar;
    o.title = title;
    return io::render_scene(scene, o);
  }

 private:
  float vmax_, radius_;
};

int run_render(const RenderArgs& a) {
  const std::vector<io::FrameFile> all = io::list_frames(a.dir);
  if (all.empty()) fail("no frame files (frame_NNNNNN.vdb) in '", a.dir, "'");
  const std::vector<io::FrameFile> chosen = choose(all, a);
  const std::filesystem::path out = a.out.empty() ? std::filesystem::path(a.dir) : std::filesystem::path(a.out);
  io::ensure_directory(out);
  const std::filesystem::path strip_path = a.strip.empty() ? out / "filmstrip.png" : std::filesystem::path(a.strip);

  // Pass 1: one camera (fitted to what all chosen frames show) and one colour scale.
  std::vector<io::Vec3d> fit_points;
  std::vector<double> fit_radii;
  float vmax = a.speed_max;
  float radius = a.radius;
  for (const io::FrameFile& ff : chosen) {
    const io::Frame f = io::read_frame(ff.path, {.solid_meshes = true});
    io::RenderScene s;
    s.particles = f.position;
    std::vector<io::RenderSphere> spheres;
    for (const io::FrameSphere& sp : f.spheres) spheres.push_back({sp.centre, sp.radius});
    s.spheres = spheres;
    for (const io::FrameMesh& m : f.solids) s.meshes.push_back({m.vertices, m.triangles});
    io::camera_points(s, fit_points, fit_radii, 5000);
    if (a.speed_max <= 0) vmax = std::max(vmax, high_speed(speeds_of(f)));
    if (radius <= 0 && f.voxel_size > 0) radius = float(0.3 * f.voxel_size);
  }
  if (!(vmax > 0)) vmax = 1;
  const io::Camera cam = io::fit_camera_beside(fit_points, fit_radii, a.width, a.height,
                                               std::min(io::colour_bar_room(), a.width / 2 - 1),
                                               std::min(io::title_room(), a.height / 2 - 1));
  const int sw = 400, sh = 360;
  const io::Camera strip_cam = io::fit_camera(fit_points, fit_radii, double(sw) / sh);
  const Renderer r(vmax, radius);

  // Which frames go into the filmstrip: a.strip_count evenly spaced, first and last kept.
  std::vector<std::size_t> strip_idx;
  const std::size_t n = chosen.size(), m = std::min<std::size_t>(n, std::max(1, a.strip_count));
  for (std::size_t i = 0; i < m; ++i) strip_idx.push_back(m == 1 ? 0 : (i * (n - 1) + (m - 1) / 2) / (m - 1));

  nlohmann::json summary;
  summary["frames"] = nlohmann::json::array();
  std::vector<io::Image> cells;
  std::vector<std::string> captions;
  for (std::size_t i = 0; i < n; ++i) {
    const io::Frame f = io::read_frame(chosen[i].path, {.solid_meshes = true});
    const std::vector<float> speed = speeds_of(f);
    char title[96];
    std::snprintf(title, sizeof title, "step %d   %s   %zu particles", f.step, io::time_caption(f.time).c_str(),
                  f.position.size());
    const std::filesystem::path png = out / (chosen[i].path.stem().string() + ".png");
    io::write_png(png, r.draw(f, speed, a.width, a.height, true, title, cam));
    spdlog::info("render: {} -> {}", chosen[i].path.string(), png.string());
    summary["frames"].push_back({{"step", f.step}, {"time", f.time}, {"particles", f.position.size()},
                                 {"png", png.string()}});
    if (std::find(strip_idx.begin(), strip_idx.end(), i) != strip_idx.end()) {
      cells.push_back(r.draw(f, speed, sw, sh, false, "", strip_cam));
      captions.push_back(io::time_caption(f.time));
    }
  }
  const io::Image legend = io::colour_bar(vmax, sh);
  io::write_png(strip_path, io::filmstrip(cells, captions, 0, &legend));
  summary["filmstrip"] = strip_path.string();
  summary["speed_max"] = vmax;
  std::cout << summary.dump(2) << std::endl;
  return kExitOk;
}

}  // namespace

void add_render_command(Cli& cli) {
  auto args = std::make_shared<RenderArgs>();
  CLI::App* sub = cli.add("render", "Draw frame files (DIR/frame_NNNNNN.vdb) into PNG pictures and a filmstrip",
                          [args] { return run_render(*args); });
  sub->add_option("DIR", args->dir, "Directory holding frame_NNNNNN.vdb files")->required()->check(CLI::ExistingDirectory);
  auto* frames = sub->add_option("--frames", args->frames, "Comma-separated steps to draw (default: all)");
  sub->add_option("--every", args->every, "Draw every K-th frame file")->check(CLI::PositiveNumber)->excludes(frames);
  sub->add_option("--out", args->out, "Directory for the PNGs (default: DIR); named like the frames, .png");
  sub->add_option("--filmstrip", args->strip, "Filmstrip PNG (default: OUT/filmstrip.png)");
  sub->add_option("--filmstrip-count", args->strip_count, "Frames in the filmstrip, evenly spaced (default 6)")
      ->check(CLI::Range(1, 32));
  sub->add_option("--width", args->width, "Picture width (default 960)")->check(CLI::Range(64, 8192));
  sub->add_option("--height", args->height, "Picture height (default 720)")->check(CLI::Range(64, 8192));
  sub->add_option("--speed-max", args->speed_max,
                  "Top of the colour scale, m/s (default: the 99.9th percentile speed over the chosen frames)");
  sub->add_option("--radius", args->radius, "Particle radius drawn, m (default: 0.3 x the frames' voxel size)");
}

}  // namespace decant::cli
