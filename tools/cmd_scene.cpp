// `decant scene SCENE`: validates a scene and prints what it resolved as JSON. A bad scene
// prints every problem (file, JSON pointer, found, expected) on stderr and exits 1.
#include <iostream>

#include "io/scene.h"
#include "tools/cli.h"

namespace decant::cli {

void add_scene_command(Cli& cli) {
  auto file = std::make_shared<std::string>();
  auto quick = std::make_shared<bool>(false);
  CLI::App* sub = cli.add("scene", "Validate a scene file and print what it resolved as JSON", [file, quick] {
    io::SceneOptions o;
    o.analyse_containers = !*quick;
    const io::Scene s = io::load_scene(*file, o);  // SceneError: main prints it, exit 1
    std::cout << io::describe_scene(s) << std::endl;
    return kExitOk;
  });
  sub->add_option("SCENE", *file, "The scene JSON file")->required();
  sub->add_flag("--no-analysis", *quick, "Skip the containers' opening analysis (faster)");
}

}  // namespace decant::cli
