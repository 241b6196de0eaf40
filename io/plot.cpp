#include "io/plot.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>

#include "kernels/error.h"

namespace decant::io {

namespace {

constexpr std::array<Rgba, 8> kPalette = {{
    {31, 119, 180, 255},   // blue
    {214, 39, 40, 255},    // red
    {44, 160, 44, 255},    // green
    {255, 127, 14, 255},   // orange
    {148, 103, 189, 255},  // purple
    {140, 86, 75, 255},    // brown
    {227, 119, 194, 255},  // pink
    {23, 190, 207, 255},   // cyan
}};
constexpr std::array<Marker, 6> kMarkers = {Marker::circle,  Marker::square, Marker::triangle,
                                            Marker::diamond, Marker::cross,  Marker::circle};

constexpr Rgba kAxis{40, 40, 40, 255};
constexpr Rgba kGridMajor{220, 220, 220, 255};
constexpr Rgba kGridMinor{238, 238, 238, 255};
constexpr int kText = 2;   // tick labels, axis labels, legend
constexpr int kTitle = 3;  // title

bool usable(double v, bool log) { return std::isfinite(v) && (!log || v > 0); }
double fwd(double v, bool log) { return log ? std::log10(v) : v; }

// Tick label: plain for moderate magnitudes, "2.5e6" otherwise.
std::string format_number(double v) {
  char buf[64];
  if (v == 0) return "0";
  const double a = std::abs(v);
  if (a >= 1e-3 && a < 1e4) {
    std::snprintf(buf, sizeof buf, "%.6g", v);
    return buf;
  }
  const int e = static_cast<int>(std::floor(std::log10(a)));
  const double m = v / std::pow(10.0, e);
  if (std::abs(m - std::round(m)) < 1e-9) std::snprintf(buf, sizeof buf, "%.0fe%d", m, e);
  else std::snprintf(buf, sizeof buf, "%.3ge%d", m, e);
  return buf;
}

struct Tick {
  double pos;  // axis units (log10 on log axes)
  bool major;  // labelled and with a major grid line
  std::string label;
};

double nice_step(double range, int target) {
  const double raw = range / std::max(target, 1);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / mag;
  const double nice = f < 1.5 ? 1 : f < 3 ? 2 : f < 7 ? 5 : 10;
  return nice * mag;
}

std::vector<Tick> make_ticks(double a0, double a1, bool log, int target) {
  std::vector<Tick> ticks;
  const double eps = 1e-9 * std::max(1.0, std::abs(a1 - a0));
  if (!log) {
    const double step = nice_step(a1 - a0, target);
    for (double t = std::ceil((a0 - eps) / step) * step; t <= a1 + eps; t += step) {
      const double v = std::abs(t) < step * 1e-6 ? 0.0 : t;
      ticks.push_back({v, true, format_number(v)});
    }
    return ticks;
  }
  const int d0 = static_cast<int>(std::floor(a0 - eps)), d1 = static_cast<int>(std::ceil(a1 + eps));
  const int decades = d1 - d0;
  const int every = std::max(1, (decades + target - 1) / std::max(target, 1));
  for (int d = d0; d <= d1; ++d)
    for (int m = 1; m <= 9; ++m) {
      const double pos = d + std::log10(static_cast<double>(m));
      if (pos < a0 - eps || pos > a1 + eps) continue;
      const double v = m * std::pow(10.0, d);
      if (m == 1) {
        ticks.push_back({pos, true, d % every == 0 ? format_number(v) : std::string()});
      } else {
        // Within less than two decades, 2 and 5 are labelled too (else nothing would be).
        const bool label = decades <= 2 && (m == 2 || m == 5);
        ticks.push_back({pos, false, label ? format_number(v) : std::string()});
      }
    }
  return ticks;
}

void axis_range(const PlotAxis& ax, const std::vector<PlotSeries>& series, bool is_x, double& a0,
                double& a1) {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const PlotSeries& s : series)
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      const double v = is_x ? s.x[i] : s.y[i];
      if (!usable(v, ax.log)) continue;
      lo = std::min(lo, fwd(v, ax.log));
      hi = std::max(hi, fwd(v, ax.log));
    }
  if (!std::isfinite(lo)) {  // no data: a unit range
    lo = 0;
    hi = 1;
  }
  if (hi - lo < 1e-12 * std::max(1.0, std::abs(hi))) {
    const double pad = ax.log ? 0.5 : std::max(std::abs(hi) * 0.1, 1.0);
    lo -= pad;
    hi += pad;
  } else {
    const double pad = 0.05 * (hi - lo);
    lo -= pad;
    hi += pad;
  }
  if (ax.min) {
    DECANT_CHECK(usable(*ax.min, ax.log), "plot axis '", ax.label, "': min ", *ax.min,
                 " is not finite (or not positive on a log axis)");
    lo = fwd(*ax.min, ax.log);
  }
  if (ax.max) {
    DECANT_CHECK(usable(*ax.max, ax.log), "plot axis '", ax.label, "': max ", *ax.max,
                 " is not finite (or not positive on a log axis)");
    hi = fwd(*ax.max, ax.log);
  }
  DECANT_CHECK(hi > lo, "plot axis '", ax.label, "': range [", lo, ", ", hi, "] is empty");
  a0 = lo;
  a1 = hi;
}

void fill_triangle(Image& img, float ax, float ay, float bx, float by, float cx, float cy, Rgba c) {
  const int x0 = static_cast<int>(std::floor(std::min({ax, bx, cx})));
  const int x1 = static_cast<int>(std::ceil(std::max({ax, bx, cx})));
  const int y0 = static_cast<int>(std::floor(std::min({ay, by, cy})));
  const int y1 = static_cast<int>(std::ceil(std::max({ay, by, cy})));
  const float area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax);
  if (std::abs(area) < 1e-6f) return;
  // 4x4 subsamples per pixel for a smooth edge.
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) {
      int in = 0;
      for (int j = 0; j < 4; ++j)
        for (int i = 0; i < 4; ++i) {
          const float px = x + (i + 0.5f) / 4, py = y + (j + 0.5f) / 4;
          const float w0 = ((bx - px) * (cy - py) - (by - py) * (cx - px)) / area;
          const float w1 = ((cx - px) * (ay - py) - (cy - py) * (ax - px)) / area;
          const float w2 = 1 - w0 - w1;
          in += (w0 >= 0 && w1 >= 0 && w2 >= 0);
        }
      if (in) img.blend(x, y, c, in / 16.0f);
    }
}

void draw_marker(Image& img, Marker m, float x, float y, Rgba c, float r) {
  switch (m) {
    case Marker::none:
    case Marker::automatic:
      return;
    case Marker::circle:
      img.fill_disc(x, y, r, c);
      return;
    case Marker::square:
      fill_triangle(img, x - r, y - r, x + r, y - r, x + r, y + r, c);
      fill_triangle(img, x - r, y - r, x + r, y + r, x - r, y + r, c);
      return;
    case Marker::triangle:
      fill_triangle(img, x, y - 1.2f * r, x + 1.1f * r, y + 0.8f * r, x - 1.1f * r, y + 0.8f * r, c);
      return;
    case Marker::diamond:
      fill_triangle(img, x, y - 1.3f * r, x + r, y, x - r, y, c);
      fill_triangle(img, x, y + 1.3f * r, x - r, y, x + r, y, c);
      return;
    case Marker::cross:
      img.draw_line(x - r, y - r, x + r, y + r, c, 2.5f);
      img.draw_line(x - r, y + r, x + r, y - r, c, 2.5f);
      return;
  }
}

}  // namespace

std::pair<double, double> PlotGeometry::to_pixel(double x, double y) const {
  const double ux = (fwd(x, x_log) - x0) / (x1 - x0);
  const double uy = (fwd(y, y_log) - y0) / (y1 - y0);
  return {left + ux * (right - left), bottom - uy * (bottom - top)};
}

Rgba plot_colour(std::size_t i) { return kPalette[i % kPalette.size()]; }
Marker plot_marker(std::size_t i) { return kMarkers[i % kMarkers.size()]; }

Image render_plot(const Plot& plot, PlotGeometry* geometry_out) {
  DECANT_CHECK(plot.width >= 200 && plot.height >= 150, "plot size ", plot.width, "x", plot.height,
               " is too small (at least 200x150)");
  for (const PlotSeries& s : plot.series)
    DECANT_CHECK(s.x.size() == s.y.size(), "plot series '", s.label, "': x has ", s.x.size(),
                 " values but y has ", s.y.size());

  PlotGeometry g;
  g.x_log = plot.x.log;
  g.y_log = plot.y.log;
  axis_range(plot.x, plot.series, true, g.x0, g.x1);
  axis_range(plot.y, plot.series, false, g.y0, g.y1);
  const std::vector<Tick> xt = make_ticks(g.x0, g.x1, g.x_log, std::max(3, plot.width / 130));
  const std::vector<Tick> yt = make_ticks(g.y0, g.y1, g.y_log, std::max(3, plot.height / 90));

  // Layout: margins sized from the text that goes in them.
  int ytick_w = 0;
  for (const Tick& t : yt) ytick_w = std::max(ytick_w, text_width(t.label, kText));
  const int th = text_height("0", kText);
  g.top = 16 + (plot.title.empty() ? 0 : text_height(plot.title, kTitle) + 14);
  g.left = 14 + (plot.y.label.empty() ? 0 : th + 12) + ytick_w + 10;
  g.right = plot.width - 30;
  g.bottom = plot.height - (12 + th + 10 + (plot.x.label.empty() ? 0 : th + 12));
  DECANT_CHECK(g.right - g.left > 50 && g.bottom - g.top > 50, "plot '", plot.title, "' of ",
               plot.width, "x", plot.height, " leaves no room for the data; make it larger");

  Image img(plot.width, plot.height, kWhite);
  auto px = [&](double a) { return g.left + (a - g.x0) / (g.x1 - g.x0) * (g.right - g.left); };
  auto py = [&](double a) { return g.bottom - (a - g.y0) / (g.y1 - g.y0) * (g.bottom - g.top); };

  // Grid lines, then ticks and labels.
  for (const Tick& t : xt) {
    const float x = static_cast<float>(px(t.pos));
    img.draw_line(x, g.top, x, g.bottom, t.major ? kGridMajor : kGridMinor, 1.0f);
  }
  for (const Tick& t : yt) {
    const float y = static_cast<float>(py(t.pos));
    img.draw_line(g.left, y, g.right, y, t.major ? kGridMajor : kGridMinor, 1.0f);
  }
  for (const Tick& t : xt) {
    const float x = static_cast<float>(px(t.pos));
    img.draw_line(x, g.bottom, x, g.bottom + (t.major ? 7 : 4), kAxis, 1.5f);
    if (!t.label.empty())
      img.draw_text(static_cast<int>(std::lround(x)), g.bottom + 10, t.label, kAxis, kText,
                    TextAlign::centre);
  }
  for (const Tick& t : yt) {
    const float y = static_cast<float>(py(t.pos));
    img.draw_line(g.left - (t.major ? 7 : 4), y, g.left, y, kAxis, 1.5f);
    if (!t.label.empty())
      img.draw_text(g.left - 10, static_cast<int>(std::lround(y)) - th / 2, t.label, kAxis, kText,
                    TextAlign::right);
  }
  img.draw_rect(g.left, g.top, g.right + 1, g.bottom + 1, kAxis, 2);

  if (!plot.title.empty())
    img.draw_text(plot.width / 2, 14, plot.title, kBlack, kTitle, TextAlign::centre);
  if (!plot.x.label.empty())
    img.draw_text((g.left + g.right) / 2, plot.height - 12 - th, plot.x.label, kBlack, kText,
                  TextAlign::centre);
  if (!plot.y.label.empty()) {
    Image label(text_width(plot.y.label, kText) + 4, th + 4, Rgba{255, 255, 255, 0});
    label.draw_text(2, 2, plot.y.label, kBlack, kText);
    const Image r = label.rotated_ccw();
    img.paste(r, 12, (g.top + g.bottom) / 2 - r.height() / 2);
  }

  // Series: lines clipped to the plot area by drawing into a sub-image, then markers.
  Image area(g.right - g.left - 3, g.bottom - g.top - 3, Rgba{255, 255, 255, 0});
  const float ox = g.left + 2.0f, oy = g.top + 2.0f;
  for (std::size_t si = 0; si < plot.series.size(); ++si) {
    const PlotSeries& s = plot.series[si];
    const Rgba c = s.colour.value_or(plot_colour(si));
    const Marker m = s.marker == Marker::automatic ? plot_marker(si) : s.marker;
    bool have_prev = false;
    float prev_x = 0, prev_y = 0;
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!usable(s.x[i], g.x_log) || !usable(s.y[i], g.y_log)) {
        have_prev = false;
        continue;
      }
      const float x = static_cast<float>(px(fwd(s.x[i], g.x_log))) - ox;
      const float y = static_cast<float>(py(fwd(s.y[i], g.y_log))) - oy;
      if (s.line && have_prev) area.draw_line(prev_x, prev_y, x, y, c, 2.5f);
      have_prev = true;
      prev_x = x;
      prev_y = y;
    }
    const float mr = s.x.size() > 60 ? 3.0f : 4.5f;  // dense series: smaller markers
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!usable(s.x[i], g.x_log) || !usable(s.y[i], g.y_log)) continue;
      draw_marker(area, m, static_cast<float>(px(fwd(s.x[i], g.x_log))) - ox,
                  static_cast<float>(py(fwd(s.y[i], g.y_log))) - oy, c, mr);
    }
  }
  img.paste(area, static_cast<int>(ox), static_cast<int>(oy));

  // Legend: a framed box in a corner of the plot area.
  if (plot.legend != LegendPlace::none && !plot.series.empty()) {
    int lw = 0;
    for (const PlotSeries& s : plot.series) lw = std::max(lw, text_width(s.label, kText));
    const int row = th + 10, sample = 36;
    const int bw = 12 + sample + 8 + lw + 12, bh = 8 + row * static_cast<int>(plot.series.size()) + 2;
    const bool right = plot.legend == LegendPlace::top_right || plot.legend == LegendPlace::bottom_right;
    const bool top = plot.legend == LegendPlace::top_right || plot.legend == LegendPlace::top_left;
    const int bx = right ? g.right - 12 - bw : g.left + 12;
    const int by = top ? g.top + 12 : g.bottom - 12 - bh;
    img.fill_rect(bx, by, bx + bw, by + bh, Rgba{255, 255, 255, 235});
    img.draw_rect(bx, by, bx + bw, by + bh, Rgba{150, 150, 150, 255}, 1);
    for (std::size_t si = 0; si < plot.series.size(); ++si) {
      const PlotSeries& s = plot.series[si];
      const Rgba c = s.colour.value_or(plot_colour(si));
      const Marker m = s.marker == Marker::automatic ? plot_marker(si) : s.marker;
      const float cy = by + 8 + row * static_cast<float>(si) + th / 2.0f;
      if (s.line) img.draw_line(bx + 12, cy, bx + 12 + sample, cy, c, 2.5f);
      draw_marker(img, m, bx + 12 + sample / 2.0f, cy, c, 4.5f);
      img.draw_text(bx + 12 + sample + 8, static_cast<int>(cy) - th / 2, s.label, kBlack, kText);
    }
  }
  if (geometry_out) *geometry_out = g;
  return img;
}

void write_plot_png(const std::filesystem::path& path, const Plot& plot) {
  write_png(path, render_plot(plot));
}

}  // namespace decant::io
