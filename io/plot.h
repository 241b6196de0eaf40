// @file plot.h
// @brief Line plots to PNG that a person can read: axes with ticks and numeric labels,
//        linear or log axes, a title, axis labels, a legend, several series each with its
//        own colour and marker.
//
// Used for scaling studies (log-log time and memory vs particles, one line per thread
// count), convergence (distance vs frame per run), outcome fractions and energies per
// planning iteration.
//
// @code
//   decant::io::Plot p;
//   p.title = "Step time";
//   p.x = {"particles", /*log=*/true};
//   p.y = {"seconds per step", /*log=*/true};
//   p.series.push_back({"1 thread", {1e4, 1e5, 1e6}, {0.01, 0.1, 1.0}});
//   p.series.push_back({"2 threads", {1e4, 1e5, 1e6}, {0.006, 0.055, 0.52}});
//   decant::io::write_plot_png("/tmp/scaling.png", p);
// @endcode
//
// Points whose x or y is not finite (or not positive on a log axis) are skipped and break
// the line there. Colours and markers default to a fixed palette by series index.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "io/png.h"

namespace decant::io {

enum class Marker { automatic, none, circle, square, triangle, diamond, cross };

struct PlotSeries {
  PlotSeries() = default;
  PlotSeries(std::string label_, std::vector<double> x_, std::vector<double> y_,
             std::optional<Rgba> colour_ = {}, Marker marker_ = Marker::automatic, bool line_ = true)
      : label(std::move(label_)), x(std::move(x_)), y(std::move(y_)), colour(colour_), marker(marker_),
        line(line_) {}
  std::string label;
  std::vector<double> x, y;          // same length
  std::optional<Rgba> colour;        // default: palette colour of the series index
  Marker marker = Marker::automatic; // default: palette marker of the series index
  bool line = true;                  // false: markers only
};

struct PlotAxis {
  PlotAxis() = default;
  PlotAxis(std::string label_, bool log_ = false, std::optional<double> min_ = {},
           std::optional<double> max_ = {})
      : label(std::move(label_)), log(log_), min(min_), max(max_) {}
  std::string label;
  bool log = false;                  // base-10 log axis
  std::optional<double> min, max;    // default: the data range with a small margin
};

enum class LegendPlace { top_right, top_left, bottom_right, bottom_left, none };

struct Plot {
  std::string title;
  PlotAxis x, y;
  std::vector<PlotSeries> series;
  int width = 900, height = 600;
  LegendPlace legend = LegendPlace::top_right;
};

// Where the data ended up: the plot area in pixels and the axis ranges (in log10 units on
// log axes). to_pixel maps a data point to its pixel centre (tests use it).
struct PlotGeometry {
  int left = 0, top = 0, right = 0, bottom = 0;  // plot area, pixels
  double x0 = 0, x1 = 1, y0 = 0, y1 = 1;          // axis range (log10 if log)
  bool x_log = false, y_log = false;
  // Data point -> pixel coordinates (x to the right, y downwards).
  std::pair<double, double> to_pixel(double x, double y) const;
};

// The palette colour and marker of series `i`.
Rgba plot_colour(std::size_t i);
Marker plot_marker(std::size_t i);

// Renders the plot. Throws decant::Error on a series whose x and y differ in length or on
// an empty/invalid explicit axis range. `geometry`, if not null, receives the layout.
Image render_plot(const Plot& plot, PlotGeometry* geometry = nullptr);
void write_plot_png(const std::filesystem::path& path, const Plot& plot);

}  // namespace decant::io
