#include "tools/cli.h"

namespace decant::cli {

// One line per subcommand; each is defined in tools/cmd_<name>.cpp.
void add_info_command(Cli& cli);
void add_scene_command(Cli& cli);
void add_container_command(Cli& cli);
void add_robot_command(Cli& cli);
void add_render_command(Cli& cli);  // tools/cmd_render.cpp
void add_bench_command(Cli& cli);
void add_plan_command(Cli& cli);   // tools/cmd_plan.cpp
void add_simulate_command(Cli& cli);  // tools/cmd_simulate.cpp
void add_scale_command(Cli& cli);     // tools/cmd_scale.cpp
void add_converge_command(Cli& cli);  // tools/cmd_converge.cpp

void add_all_commands(Cli& cli) {
  add_info_command(cli);
  add_scene_command(cli);
  add_container_command(cli);
  add_robot_command(cli);
  add_render_command(cli);
  add_bench_command(cli);
  add_plan_command(cli);
  add_simulate_command(cli);
  add_scale_command(cli);
  add_converge_command(cli);
}

}  // namespace decant::cli
