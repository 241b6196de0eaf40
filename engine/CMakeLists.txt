# decant_engine: the liquid world (model/state, the per-step task graph, passes).
# Links decant_kernels only; includes no planner or io header.
configure_file(version.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/version.cpp @ONLY)
add_library(decant_engine
  ${CMAKE_CURRENT_BINARY_DIR}/version.cpp
  scenes.cpp
  simulator.cpp
  faults.cpp        # numerical fault counters (issue 10)
  viscosity.cpp
)
target_include_directories(decant_engine PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(decant_engine
  PUBLIC decant_kernels spdlog::spdlog
  PRIVATE decant_warnings)
