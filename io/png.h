// @file png.h
// @brief An RGBA image, a few drawing primitives (lines, rectangles, discs, text) and a PNG
//        writer. The pictures of decant (plots, renders, filmstrips) are all made of these.
//
// Pixels are 8-bit sRGB RGBA, row-major, row 0 at the top. Drawing clips to the image, so
// callers never check bounds. Text is stb_easy_font's vector font drawn as filled rectangles
// `scale` pixels per font unit (scale 2 is about 14 px tall: legible at 100%).
//
// @code
//   decant::io::Image img(320, 200, decant::io::kWhite);
//   img.draw_line(10, 10, 300, 190, {200, 0, 0, 255}, 2.0f);
//   img.draw_text(20, 20, "hello", decant::io::kBlack, 2);
//   decant::io::write_png("/tmp/hello.png", img);   // atomic: whole file or none
// @endcode
#pragma once

#include <cstdint>
#include <filesystem>
#include <string_view>
#include <vector>

namespace decant::io {

struct Rgba {
  std::uint8_t r = 0, g = 0, b = 0, a = 255;
  friend bool operator==(const Rgba&, const Rgba&) = default;
};

inline constexpr Rgba kWhite{255, 255, 255, 255};
inline constexpr Rgba kBlack{0, 0, 0, 255};
inline constexpr Rgba kGrey{128, 128, 128, 255};

enum class TextAlign { left, centre, right };

class Image {
 public:
  Image() = default;
  Image(int width, int height, Rgba fill = kWhite);

  int width() const { return width_; }
  int height() const { return height_; }
  bool empty() const { return width_ == 0 || height_ == 0; }
  // RGBA bytes, row-major, top row first; size 4 * width * height.
  const std::vector<std::uint8_t>& bytes() const { return px_; }

  bool inside(int x, int y) const { return x >= 0 && y >= 0 && x < width_ && y < height_; }
  // Out-of-range reads throw decant::Error (naming the coordinates); writes are clipped.
  Rgba at(int x, int y) const;
  void set(int x, int y, Rgba c);
  // Source-over blend of `c` with coverage `alpha` in [0,1] (times c.a/255).
  void blend(int x, int y, Rgba c, float alpha = 1.0f);

  void fill(Rgba c);
  void fill_rect(int x0, int y0, int x1, int y1, Rgba c);      // inclusive-exclusive
  void draw_rect(int x0, int y0, int x1, int y1, Rgba c, int thickness = 1);
  // Anti-aliased line of the given width in pixels (capsule coverage).
  void draw_line(float x0, float y0, float x1, float y1, Rgba c, float width = 1.0f);
  void fill_disc(float cx, float cy, float radius, Rgba c);    // anti-aliased edge
  // Copies `src` with its top-left corner at (x, y), clipped; alpha-blended.
  void paste(const Image& src, int x, int y);
  // Box-filter downsample by an integer factor (supersampling).
  Image downsampled(int factor) const;
  // The image turned 90 degrees counter-clockwise (text for vertical axis labels).
  Image rotated_ccw() const;

  // Text with its top-left corner at (x, y) (or centred/right-aligned on x).
  void draw_text(int x, int y, std::string_view text, Rgba c, int scale = 2,
                 TextAlign align = TextAlign::left);

 private:
  int width_ = 0, height_ = 0;
  std::vector<std::uint8_t> px_;
};

// Size in pixels of `text` drawn at `scale` (one line; '\n' starts a new line).
int text_width(std::string_view text, int scale = 2);
int text_height(std::string_view text, int scale = 2);

// PNG bytes of `img` (RGBA, 8 bits per channel).
std::vector<std::uint8_t> encode_png(const Image& img);
// Writes `img` as a PNG atomically (io/atomic_file.h); decant::Error names the path.
void write_png(const std::filesystem::path& path, const Image& img);

}  // namespace decant::io
