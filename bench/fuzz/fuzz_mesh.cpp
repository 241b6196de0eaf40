// libFuzzer target: a mesh file through io::load_mesh (tinyobjloader for OBJ, our own STL
// reader; issue 10). The first byte picks the format ('s': .stl, anything else: .obj), the
// rest is the file. Any input must end in a mesh or a decant::Error.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "io/mesh_loader.h"
#include "kernels/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static const std::filesystem::path base =
      std::filesystem::temp_directory_path() / ("decant_fuzz_" + std::to_string(getpid()));
  const std::filesystem::path file = base.string() + (data[0] == 's' ? ".stl" : ".obj");
  {
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data + 1), static_cast<std::streamsize>(size - 1));
  }
  try {
    (void)decant::io::load_mesh(file);
  } catch (const decant::Error&) {
  }
  return 0;
}
