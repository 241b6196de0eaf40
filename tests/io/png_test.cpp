#include "io/png.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "kernels/error.h"
#include "tests/temp_dir.h"

#define STB_IMAGE_STATIC
#define STB_IMAGE_IMPLEMENTATION
#include <stb/stb_image.h>

namespace fs = std::filesystem;
using decant::io::Image;
using decant::io::Rgba;

namespace {
std::uint32_t be32(const std::uint8_t* p) {
  return (std::uint32_t(p[0]) << 24) | (std::uint32_t(p[1]) << 16) | (std::uint32_t(p[2]) << 8) | p[3];
}
}  // namespace

TEST(Png, SignatureAndHeaderSize) {
  Image img(37, 21, Rgba{10, 20, 30, 255});
  const auto bytes = decant::io::encode_png(img);
  ASSERT_GT(bytes.size(), 33u);
  const std::uint8_t sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  EXPECT_EQ(0, std::memcmp(bytes.data(), sig, 8));
  EXPECT_EQ(13u, be32(&bytes[8]));  // IHDR length
  EXPECT_EQ(0, std::memcmp(&bytes[12], "IHDR", 4));
  EXPECT_EQ(37u, be32(&bytes[16]));
  EXPECT_EQ(21u, be32(&bytes[20]));
  EXPECT_EQ(8, bytes[24]);  // bit depth
  EXPECT_EQ(6, bytes[25]);  // colour type RGBA
}

TEST(Png, DecodesBackToTheSamePixels) {
  Image img(50, 40, decant::io::kWhite);
  for (int y = 0; y < 40; ++y)
    for (int x = 0; x < 50; ++x)
      img.set(x, y, Rgba{std::uint8_t(x * 5), std::uint8_t(y * 6), std::uint8_t((x * y) & 255), std::uint8_t(255 - x)});
  const auto bytes = decant::io::encode_png(img);
  int w = 0, h = 0, comp = 0;
  unsigned char* px = stbi_load_from_memory(bytes.data(), int(bytes.size()), &w, &h, &comp, 4);
  ASSERT_NE(px, nullptr) << stbi_failure_reason();
  EXPECT_EQ(w, 50);
  EXPECT_EQ(h, 40);
  EXPECT_EQ(0, std::memcmp(px, img.bytes().data(), img.bytes().size()));  // lossless: exact
  stbi_image_free(px);
}

TEST(Png, WritesAtomicallyAndNamesTheFileOnFailure) {
  const decant::test::TempDir tmp("png_atomic");
  const fs::path& d = tmp.path();
  const fs::path p = d / "a.png";
  decant::io::write_png(p, Image(8, 8, decant::io::kBlack));
  ASSERT_TRUE(fs::is_regular_file(p));
  for (const auto& e : fs::directory_iterator(d)) EXPECT_EQ(e.path().filename(), "a.png");  // no .tmp left
  std::ifstream in(p, std::ios::binary);
  std::string head(8, '\0');
  in.read(head.data(), 8);
  EXPECT_EQ(head.substr(1, 3), "PNG");
  try {
    decant::io::write_png(d / "missing" / "b.png", Image(8, 8));
    FAIL() << "expected decant::Error";
  } catch (const decant::Error& e) {
    EXPECT_NE(std::string(e.what()).find("missing"), std::string::npos) << e.what();
  }
  EXPECT_THROW(decant::io::encode_png(Image()), decant::Error);
}

TEST(Png, TextInksOnlyInsideItsBox) {
  Image img(200, 60, decant::io::kWhite);
  const int x = 20, y = 15, s = 2;
  img.draw_text(x, y, "t = 1.25 s", decant::io::kBlack, s);
  const int w = decant::io::text_width("t = 1.25 s", s), h = decant::io::text_height("t = 1.25 s", s);
  EXPECT_GT(w, 60);  // ~6 font units a character at scale 2: legible
  EXPECT_GE(h, 14);
  int inside = 0, outside = 0;
  for (int j = 0; j < img.height(); ++j)
    for (int i = 0; i < img.width(); ++i) {
      const bool ink = img.at(i, j) == decant::io::kBlack;
      const bool in_box = i >= x && i < x + w && j >= y && j < y + h;
      (in_box ? inside : outside) += ink;
    }
  EXPECT_GT(inside, 100);
  EXPECT_EQ(outside, 0);
}

TEST(Png, LinesBlendAndClip) {
  Image img(40, 40, decant::io::kWhite);
  img.draw_line(-10, 20.5f, 50, 20.5f, Rgba{200, 0, 0, 255}, 3.0f);  // runs off both sides
  EXPECT_EQ(img.at(20, 20), (Rgba{200, 0, 0, 255}));  // centre row fully covered
  EXPECT_EQ(img.at(20, 5), decant::io::kWhite);
  EXPECT_THROW(img.at(40, 0), decant::Error);
  img.blend(0, 0, Rgba{0, 0, 0, 255}, 0.5f);
  EXPECT_NEAR(img.at(0, 0).r, 128, 1);
}
