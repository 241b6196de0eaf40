// @file run_decant.h
// @brief Runs the `decant` executable under test (DECANT_EXE) through the shell and returns
// its exit code and output: the one helper every CLI contract test in tests/tools uses.
#pragma once

#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

namespace decant::test {

struct DecantRun {
  int code = -1;    // the exit status; -1 when killed by a signal
  std::string out;  // stdout (and stderr too with StderrTo::out)
  std::string err;  // stderr with StderrTo::separate, else empty
};

enum class StderrTo {
  out,       // merged into `out` (2>&1)
  discard,   // dropped (2>/dev/null): `out` is exactly what stdout carried, e.g. one JSON document
  separate,  // captured on its own into `err`
};

// `args` is appended to the executable's path as shell words (quote paths with spaces yourself).
inline DecantRun run_decant(const std::string& args, StderrTo stderr_to = StderrTo::out) {
  namespace fs = std::filesystem;
  static int calls = 0;
  const fs::path err_file =
      fs::temp_directory_path() / ("decant_cli_" + std::to_string(::getpid()) + "_" + std::to_string(++calls) + ".err");
  std::string cmd = std::string(DECANT_EXE) + " " + args;
  switch (stderr_to) {
    case StderrTo::out: cmd += " 2>&1"; break;
    case StderrTo::discard: cmd += " 2>/dev/null"; break;
    case StderrTo::separate: cmd += " 2>" + err_file.string(); break;
  }
  DecantRun r;
  FILE* pipe = popen(cmd.c_str(), "r");
  if (pipe == nullptr) return r;
  std::array<char, 4096> buf{};
  while (std::size_t n = std::fread(buf.data(), 1, buf.size(), pipe)) r.out.append(buf.data(), n);
  const int status = pclose(pipe);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (stderr_to == StderrTo::separate) {
    std::ifstream e(err_file);
    r.err.assign(std::istreambuf_iterator<char>(e), std::istreambuf_iterator<char>());
    fs::remove(err_file);
  }
  return r;
}

}  // namespace decant::test
