# tools/: the faces. The `decant` executable (and, later, the C API's shared library).
add_library(decant_cli_commands OBJECT
  commands.cpp
  cmd_info.cpp
  cmd_render.cpp
  cmd_bench.cpp
  progress.cpp
  interrupt.cpp
)
target_include_directories(decant_cli_commands PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(decant_cli_commands
  PUBLIC decant_io decant_planner CLI11::CLI11 nlohmann_json::nlohmann_json spdlog::spdlog
  PRIVATE decant_warnings)

add_executable(decant main.cpp)
target_link_libraries(decant PRIVATE decant_cli_commands decant_warnings)
