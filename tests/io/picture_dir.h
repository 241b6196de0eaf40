// @file picture_dir.h
// @brief Where the io tests leave pictures for a person to look at: $TMPDIR/decant_pictures.
#pragma once

#include <filesystem>

namespace decant::test {

inline std::filesystem::path picture_dir() {
  std::filesystem::path d = std::filesystem::temp_directory_path() / "decant_pictures";
  std::filesystem::create_directories(d);
  return d;
}

}  // namespace decant::test
