// libFuzzer target: a scene file's text through io::parse_scene (issue 10). Any input must
// end in a Scene or a decant::Error (SceneError) — never a crash, a hang, a sanitizer
// report or another exception type. Container analysis is off (it is the planner's, not
// the parser's, and takes ~1 s per container); meshes and URDFs named by the input are
// loaded relative to the seed folder, so the corpus's real files are reachable.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include <spdlog/spdlog.h>

#include "io/scene.h"
#include "kernels/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const bool quiet = [] {
    spdlog::set_level(spdlog::level::off);
    return true;
  }();
  (void)quiet;
  const std::string text(reinterpret_cast<const char*>(data), size);
  const char* dir = std::getenv("DECANT_FUZZ_SCENE_DIR");  // where relative paths resolve
  decant::io::SceneOptions o;
  o.analyse_containers = false;
  try {
    (void)decant::io::parse_scene(text, std::string(dir ? dir : "/tmp") + "/fuzz.json", o);
  } catch (const decant::Error&) {
  }
  return 0;
}
