#include "io/plot.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "kernels/error.h"
#include "picture_dir.h"

namespace fs = std::filesystem;
using namespace decant::io;

namespace {
using decant::test::picture_dir;
Rgba pixel_at(const Image& img, std::pair<double, double> p) {
  return img.at(static_cast<int>(std::floor(p.first)), static_cast<int>(std::floor(p.second)));
}
int count_colour(const Image& img, Rgba c, int x0, int y0, int x1, int y1) {
  int n = 0;
  for (int y = std::max(0, y0); y < std::min(img.height(), y1); ++y)
    for (int x = std::max(0, x0); x < std::min(img.width(), x1); ++x) n += img.at(x, y) == c;
  return n;
}
}  // namespace

// A point on a line is the series colour: the line is 2.5 px wide, so a pixel whose centre
// is within 0.71 px of a data point is fully covered (exact colour, no tolerance needed).
TEST(Plot, LinePixelsAreTheSeriesColour) {
  Plot p;
  p.title = "linear";
  p.x.label = "frame";
  p.y.label = "distance (m)";
  const Rgba red{214, 39, 40, 255}, blue{31, 119, 180, 255};
  PlotSeries a{"a", {0, 2, 4, 6, 8, 10}, {0, 2, 4, 6, 8, 10}, red, Marker::none};
  PlotSeries b{"b", {0, 10}, {10, 0}, blue, Marker::none};
  p.series = {a, b};
  p.legend = LegendPlace::none;
  PlotGeometry g;
  const Image img = render_plot(p, &g);
  EXPECT_EQ(img.width(), 900);
  EXPECT_EQ(img.height(), 600);
  EXPECT_EQ(pixel_at(img, g.to_pixel(3, 3)), red);
  EXPECT_EQ(pixel_at(img, g.to_pixel(7, 7)), red);
  EXPECT_EQ(pixel_at(img, g.to_pixel(2, 8)), blue);
  // Far from both lines: background (white or a light grid line), never a series colour.
  const Rgba off = pixel_at(img, g.to_pixel(8, 2.5));
  EXPECT_NE(off, red);
  EXPECT_NE(off, blue);
  // Axes: the frame is dark on all four sides of the plot area.
  for (auto [x, y] : {std::pair{g.left, (g.top + g.bottom) / 2}, std::pair{(g.left + g.right) / 2, g.bottom},
                      std::pair{g.right, (g.top + g.bottom) / 2}, std::pair{(g.left + g.right) / 2, g.top}}) {
    const Rgba c = img.at(x, y);
    EXPECT_LT(c.r + c.g + c.b, 3 * 80) << "axis pixel (" << x << ", " << y << ")";
  }
  // Tick labels below the x axis and left of the y axis: dark text pixels there.
  EXPECT_GT(count_colour(img, Rgba{40, 40, 40, 255}, g.left - 20, g.bottom + 8, g.right + 20, g.bottom + 30), 50);
  EXPECT_GT(count_colour(img, Rgba{40, 40, 40, 255}, 0, g.top, g.left - 8, g.bottom), 50);
}

TEST(Plot, LogAxesPlaceDecadesEvenly) {
  Plot p;
  p.x = {"particles", true};
  p.y = {"seconds", true};
  const Rgba green{44, 160, 44, 255};
  p.series = {{"t", {1e3, 1e4, 1e5, 1e6}, {1e-3, 1e-2, 1e-1, 1}, green, Marker::none}};
  PlotGeometry g;
  const Image img = render_plot(p, &g);
  EXPECT_TRUE(g.x_log && g.y_log);
  const auto a = g.to_pixel(1e3, 1e-3), b = g.to_pixel(1e4, 1e-2), c = g.to_pixel(1e5, 1e-1);
  EXPECT_NEAR(b.first - a.first, c.first - b.first, 1e-9);
  EXPECT_NEAR(b.second - a.second, c.second - b.second, 1e-9);
  EXPECT_EQ(pixel_at(img, g.to_pixel(std::sqrt(1e4 * 1e5), std::sqrt(1e-2 * 1e-1))), green);
}

TEST(Plot, LegendShowsEachSeries) {
  Plot p;
  p.series = {{"one", {0, 1}, {0, 1}}, {"two", {0, 1}, {1, 0}}, {"three", {0, 1}, {0.5, 0.5}}};
  PlotGeometry g;
  const Image img = render_plot(p, &g);
  // The legend box sits in the top-right corner of the plot area; each palette colour
  // appears there (its line sample and marker).
  for (std::size_t i = 0; i < 3; ++i)
    EXPECT_GT(count_colour(img, plot_colour(i), (g.left + g.right) / 2, g.top, g.right, g.top + 120), 20)
        << "series " << i;
  EXPECT_NE(plot_colour(0), plot_colour(1));
  EXPECT_NE(plot_marker(0), plot_marker(1));
}

TEST(Plot, RejectsBadInput) {
  Plot p;
  p.series = {{"bad", {0, 1, 2}, {0, 1}}};
  EXPECT_THROW(render_plot(p), decant::Error);
  Plot q;
  q.x.log = true;
  q.x.min = -1.0;
  EXPECT_THROW(render_plot(q), decant::Error);
  Plot r;
  r.width = 10;
  EXPECT_THROW(render_plot(r), decant::Error);
  // Non-finite and non-positive points on a log axis are skipped, not an error.
  Plot s;
  s.y.log = true;
  s.series = {{"gaps", {0, 1, 2, 3}, {1, NAN, -1, 10}}};
  EXPECT_NO_THROW(render_plot(s));
}

// Pictures to look at: a scaling study (log-log, one line per thread count) and a
// convergence plot (linear, many points).
TEST(Plot, WritesPicturesToLookAt) {
  Plot s;
  s.title = "Step time vs particles";
  s.x = {"particles", true};
  s.y = {"seconds per step", true};
  for (int threads : {1, 2, 4, 8}) {
    PlotSeries ser{std::to_string(threads) + (threads == 1 ? " thread" : " threads"), {}, {}};
    for (double n : {1e4, 3e4, 1e5, 3e5, 1e6, 3e6}) {
      ser.x.push_back(n);
      ser.y.push_back(2e-6 * n / std::pow(threads, 0.85) + 0.002);
    }
    s.series.push_back(ser);
  }
  s.legend = LegendPlace::top_left;
  write_plot_png(picture_dir() / "plot_scaling.png", s);

  Plot c;
  c.title = "Convergence of the pour";
  c.x = {"frame", false};
  c.y = {"distance to goal (m)", false};
  for (int run = 0; run < 3; ++run) {
    PlotSeries ser{"run " + std::to_string(run + 1), {}, {}};
    for (int f = 0; f <= 120; ++f) {
      ser.x.push_back(f);
      ser.y.push_back(0.3 * std::exp(-f / (20.0 + 10 * run)) + 0.01 * std::sin(f * 0.3 + run));
    }
    c.series.push_back(ser);
  }
  write_plot_png(picture_dir() / "plot_convergence.png", c);
  EXPECT_TRUE(fs::is_regular_file(picture_dir() / "plot_scaling.png"));
  EXPECT_TRUE(fs::is_regular_file(picture_dir() / "plot_convergence.png"));
}
