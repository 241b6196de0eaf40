// @file atomic_file.h
// @brief Outputs appear whole or not at all: write to a temporary name, then rename.
//
// A planning run that fails or is interrupted must leave no half-written file behind
// (README: "no half-written output"). rename(2) within one directory is atomic on POSIX.
#pragma once

#include <filesystem>
#include <functional>
#include <ostream>
#include <string_view>

namespace decant::io {

// Calls `write` with a stream onto `path`.tmp.<pid>, flushes, checks the stream, then
// renames it onto `path`. On any failure (an exception from `write`, a bad stream, a
// failed rename) the temporary is removed and decant::Error names the path.
void write_file_atomically(const std::filesystem::path& path,
                           const std::function<void(std::ostream&)>& write);

// Convenience: the whole content at once.
void write_text_atomically(const std::filesystem::path& path, std::string_view text);

// Creates `dir` and its parents if missing; throws decant::Error if it is not a directory.
void ensure_directory(const std::filesystem::path& dir);

}  // namespace decant::io
