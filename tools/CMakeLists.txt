# tools/: the faces. The `decant` executable (and, later, the C API's shared library).
add_library(decant_cli_commands OBJECT
  commands.cpp
  cmd_info.cpp
  cmd_robot.cpp
  cmd_container.cpp
  cmd_scene.cpp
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

# The C API: tools/include/decant.h over the same layers, as libdecant.so. Only the
# DECANT_API functions are exported (-fvisibility=hidden for this target's own code).
add_library(decant_c SHARED c_api.cpp)
set_target_properties(decant_c PROPERTIES
  OUTPUT_NAME decant
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}
  CXX_VISIBILITY_PRESET hidden
  VISIBILITY_INLINES_HIDDEN ON
  PUBLIC_HEADER include/decant.h)
target_include_directories(decant_c
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>
  PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(decant_c PRIVATE $<BUILD_INTERFACE:decant_io> $<BUILD_INTERFACE:decant_planner> $<BUILD_INTERFACE:decant_warnings>)
target_link_options(decant_c PRIVATE -Wl,--exclude-libs,ALL)  # keep the layers' symbols inside

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
# The layers are shared libraries here (Debian's FindOpenVDB turns BUILD_SHARED_LIBS on);
# they are installed beside libdecant.so as its private dependencies. The package config
# defines the imported target decant::decant itself, so no export set is needed.
set_target_properties(decant_c decant_kernels decant_engine decant_planner decant_io PROPERTIES
  INSTALL_RPATH "$ORIGIN")
set_target_properties(decant PROPERTIES INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
install(TARGETS decant_c
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        PUBLIC_HEADER DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS decant_kernels decant_engine decant_planner decant_io
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS decant RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
configure_package_config_file(${CMAKE_CURRENT_SOURCE_DIR}/decantConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/decantConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/decant
  PATH_VARS CMAKE_INSTALL_LIBDIR CMAKE_INSTALL_INCLUDEDIR)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/decantConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/decantConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/decantConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/decant)
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/decant.pc.in ${CMAKE_CURRENT_BINARY_DIR}/decant.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/decant.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
# decant plan --init-only (issue 6).
target_sources(decant_cli_commands PRIVATE cmd_plan.cpp plan_run.cpp)
# decant simulate (issue 9).
target_sources(decant_cli_commands PRIVATE cmd_simulate.cpp)
# decant scale (issue 8): the scaling study over particles and threads.
target_sources(decant_cli_commands PRIVATE cmd_scale.cpp)
# decant bench paper (issue 8): the paper's four benchmarks, its Table 2.
target_sources(decant_cli_commands PRIVATE cmd_bench_paper.cpp)
set_source_files_properties(cmd_bench_paper.cpp PROPERTIES
  COMPILE_DEFINITIONS "DECANT_BENCH_SCENES=\"${PROJECT_SOURCE_DIR}/bench/scenes\"")
# decant converge (issue 8): the paper's Figure 12 (grid convergence, valid streamlines).
target_sources(decant_cli_commands PRIVATE cmd_converge.cpp surface_distance.cpp)
set_source_files_properties(cmd_converge.cpp PROPERTIES
  COMPILE_DEFINITIONS "DECANT_CONVERGE_SCENE=\"${PROJECT_SOURCE_DIR}/tests/data/scenes/small_pour.json\"")
