#include "io/png.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "io/atomic_file.h"
#include "kernels/error.h"

// stb is compiled here once, with static linkage so no other copy (Debian's libstb) can clash.
#define STB_IMAGE_WRITE_STATIC
#define STB_IMAGE_WRITE_IMPLEMENTATION
#include <stb/stb_image_write.h>
#include <stb/stb_easy_font.h>

namespace decant::io {

Image::Image(int width, int height, Rgba fill_colour) : width_(width), height_(height) {
  DECANT_CHECK(width >= 0 && height >= 0 && static_cast<long long>(width) * height < (1LL << 28),
               "image size ", width, "x", height, " is negative or too large");
  px_.resize(static_cast<std::size_t>(width) * height * 4);
  fill(fill_colour);
}

Rgba Image::at(int x, int y) const {
  if (!inside(x, y)) fail("pixel (", x, ", ", y, ") is outside the ", width_, "x", height_, " image");
  const std::uint8_t* p = &px_[(static_cast<std::size_t>(y) * width_ + x) * 4];
  return {p[0], p[1], p[2], p[3]};
}

void Image::set(int x, int y, Rgba c) {
  if (!inside(x, y)) return;
  std::uint8_t* p = &px_[(static_cast<std::size_t>(y) * width_ + x) * 4];
  p[0] = c.r;
  p[1] = c.g;
  p[2] = c.b;
  p[3] = c.a;
}

void Image::blend(int x, int y, Rgba c, float alpha) {
  if (!inside(x, y)) return;
  const float a = std::clamp(alpha, 0.0f, 1.0f) * (c.a / 255.0f);
  if (a <= 0.0f) return;
  std::uint8_t* p = &px_[(static_cast<std::size_t>(y) * width_ + x) * 4];
  auto mix = [a](std::uint8_t dst, std::uint8_t src) {
    return static_cast<std::uint8_t>(std::lround(dst + (src - dst) * a));
  };
  p[0] = mix(p[0], c.r);
  p[1] = mix(p[1], c.g);
  p[2] = mix(p[2], c.b);
  p[3] = static_cast<std::uint8_t>(std::lround(p[3] + (255 - p[3]) * a));
}

void Image::fill(Rgba c) {
  for (std::size_t i = 0; i < px_.size(); i += 4) {
    px_[i] = c.r;
    px_[i + 1] = c.g;
    px_[i + 2] = c.b;
    px_[i + 3] = c.a;
  }
}

void Image::fill_rect(int x0, int y0, int x1, int y1, Rgba c) {
  x0 = std::max(x0, 0);
  y0 = std::max(y0, 0);
  x1 = std::min(x1, width_);
  y1 = std::min(y1, height_);
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) c.a == 255 ? set(x, y, c) : blend(x, y, c);
}

void Image::draw_rect(int x0, int y0, int x1, int y1, Rgba c, int t) {
  fill_rect(x0, y0, x1, y0 + t, c);
  fill_rect(x0, y1 - t, x1, y1, c);
  fill_rect(x0, y0, x0 + t, y1, c);
  fill_rect(x1 - t, y0, x1, y1, c);
}

void Image::draw_line(float x0, float y0, float x1, float y1, Rgba c, float w) {
  const float h = 0.5f * w;
  const int bx0 = static_cast<int>(std::floor(std::min(x0, x1) - h - 1));
  const int bx1 = static_cast<int>(std::ceil(std::max(x0, x1) + h + 1));
  const int by0 = static_cast<int>(std::floor(std::min(y0, y1) - h - 1));
  const int by1 = static_cast<int>(std::ceil(std::max(y0, y1) + h + 1));
  const float dx = x1 - x0, dy = y1 - y0, len2 = dx * dx + dy * dy;
  for (int y = std::max(by0, 0); y <= std::min(by1, height_ - 1); ++y)
    for (int x = std::max(bx0, 0); x <= std::min(bx1, width_ - 1); ++x) {
      // Pixel centres at integer + 0.5.
      const float px = x + 0.5f - x0, py = y + 0.5f - y0;
      const float t = len2 > 0 ? std::clamp((px * dx + py * dy) / len2, 0.0f, 1.0f) : 0.0f;
      const float ex = px - t * dx, ey = py - t * dy;
      const float d = std::sqrt(ex * ex + ey * ey);
      const float cover = std::clamp(h + 0.5f - d, 0.0f, 1.0f);
      if (cover > 0) blend(x, y, c, cover);
    }
}

void Image::fill_disc(float cx, float cy, float r, Rgba c) {
  for (int y = static_cast<int>(std::floor(cy - r - 1)); y <= static_cast<int>(cy + r + 1); ++y)
    for (int x = static_cast<int>(std::floor(cx - r - 1)); x <= static_cast<int>(cx + r + 1); ++x) {
      const float dx = x + 0.5f - cx, dy = y + 0.5f - cy;
      const float cover = std::clamp(r + 0.5f - std::sqrt(dx * dx + dy * dy), 0.0f, 1.0f);
      if (cover > 0) blend(x, y, c, cover);
    }
}

void Image::paste(const Image& src, int x, int y) {
  for (int j = 0; j < src.height(); ++j)
    for (int i = 0; i < src.width(); ++i) {
      const Rgba c = src.at(i, j);
      if (c.a == 255) set(x + i, y + j, c);
      else blend(x + i, y + j, c);
    }
}

Image Image::downsampled(int f) const {
  DECANT_CHECK(f >= 1, "downsample factor must be >= 1, got ", f);
  if (f == 1) return *this;
  Image out(width_ / f, height_ / f);
  const int n = f * f;
  for (int y = 0; y < out.height_; ++y)
    for (int x = 0; x < out.width_; ++x) {
      int sum[4] = {0, 0, 0, 0};
      for (int j = 0; j < f; ++j)
        for (int i = 0; i < f; ++i) {
          const std::uint8_t* p = &px_[(static_cast<std::size_t>(y * f + j) * width_ + x * f + i) * 4];
          for (int k = 0; k < 4; ++k) sum[k] += p[k];
        }
      std::uint8_t* q = &out.px_[(static_cast<std::size_t>(y) * out.width_ + x) * 4];
      for (int k = 0; k < 4; ++k) q[k] = static_cast<std::uint8_t>((sum[k] + n / 2) / n);
    }
  return out;
}

Image Image::rotated_ccw() const {
  Image out(height_, width_);
  for (int y = 0; y < height_; ++y)
    for (int x = 0; x < width_; ++x) out.set(y, width_ - 1 - x, at(x, y));
  return out;
}

namespace {
struct FontVertex {
  float x, y, z;
  unsigned char colour[4];
};
}  // namespace

int text_width(std::string_view text, int scale) {
  std::string s(text);
  return stb_easy_font_width(s.data()) * scale;
}

int text_height(std::string_view text, int scale) {
  std::string s(text);
  // stb_easy_font_height counts the line height (12 units); the glyphs are about 7 tall.
  const int lines = 1 + static_cast<int>(std::count(s.begin(), s.end(), '\n'));
  return ((lines - 1) * 12 + 8) * scale;
}

void Image::draw_text(int x, int y, std::string_view text, Rgba c, int scale, TextAlign align) {
  if (text.empty()) return;
  std::string s(text);
  if (align != TextAlign::left) {
    const int w = text_width(text, scale);
    x -= align == TextAlign::centre ? w / 2 : w;
  }
  std::vector<FontVertex> quads(s.size() * 70 + 64);  // stb: ~270 bytes per character
  const int n = stb_easy_font_print(0, 0, s.data(), nullptr, quads.data(),
                                    static_cast<int>(quads.size() * sizeof(FontVertex)));
  for (int q = 0; q < n; ++q) {
    const FontVertex* v = &quads[static_cast<std::size_t>(q) * 4];
    const float qx0 = std::min({v[0].x, v[1].x, v[2].x, v[3].x});
    const float qx1 = std::max({v[0].x, v[1].x, v[2].x, v[3].x});
    const float qy0 = std::min({v[0].y, v[1].y, v[2].y, v[3].y});
    const float qy1 = std::max({v[0].y, v[1].y, v[2].y, v[3].y});
    fill_rect(x + static_cast<int>(std::lround(qx0 * scale)), y + static_cast<int>(std::lround(qy0 * scale)),
              x + static_cast<int>(std::lround(qx1 * scale)), y + static_cast<int>(std::lround(qy1 * scale)), c);
  }
}

namespace {
void append_bytes(void* context, void* data, int size) {
  auto* out = static_cast<std::vector<std::uint8_t>*>(context);
  const auto* p = static_cast<const std::uint8_t*>(data);
  out->insert(out->end(), p, p + size);
}
}  // namespace

std::vector<std::uint8_t> encode_png(const Image& img) {
  DECANT_CHECK(!img.empty(), "cannot encode an empty (", img.width(), "x", img.height(), ") image as PNG");
  std::vector<std::uint8_t> out;
  if (!stbi_write_png_to_func(append_bytes, &out, img.width(), img.height(), 4, img.bytes().data(),
                              img.width() * 4))
    fail("PNG encoding of a ", img.width(), "x", img.height(), " image failed");
  return out;
}

void write_png(const std::filesystem::path& path, const Image& img) {
  const std::vector<std::uint8_t> bytes = encode_png(img);
  write_file_atomically(path, [&](std::ostream& os) {
    os.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  });
}

}  // namespace decant::io
