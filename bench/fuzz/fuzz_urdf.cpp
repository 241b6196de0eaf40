// libFuzzer target: a URDF file through io::load_urdf (urdfdom + our model building;
// issue 10). Any input must end in a RobotModel or a decant::Error. load_urdf reads a path,
// so the input is written to a per-process file first.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include <spdlog/spdlog.h>

#include "io/urdf_loader.h"
#include "kernels/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::filesystem::path file = [] {
    spdlog::set_level(spdlog::level::off);
    return std::filesystem::temp_directory_path() / ("decant_fuzz_" + std::to_string(getpid()) + ".urdf");
  }();
  {
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  try {
    (void)decant::io::load_urdf(file);
  } catch (const decant::Error&) {
  }
  return 0;
}
