# decant_io: files in and out (scene JSON, URDF, meshes, VDB frames, CSV/JSON, PNG).
# Turns files into the models of engine and planner; nothing below io includes io.
add_library(decant_io
  atomic_file.cpp
  trajectory_io.cpp
  png.cpp            # outputs: images, plots, renders, VDB frames
  plot.cpp
  render.cpp
  vdb_frames.cpp
  urdf_loader.cpp
  scene.cpp
  mesh_loader.cpp
)
target_include_directories(decant_io PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(decant_io
  PUBLIC decant_planner nlohmann_json::nlohmann_json
  PRIVATE decant_warnings urdfdom::urdfdom_model spdlog::spdlog
          tinyobjloader::tinyobjloader_double)
# Trajectory optimization records as JSON (issue 6).
target_sources(decant_io PRIVATE solve_record_io.cpp plan_record_io.cpp)
# The planning problem of a scene (issue 6).
target_sources(decant_io PRIVATE scene_to_problem.cpp scene_to_liquid.cpp)
# Reliability (issue 10): a run's memory estimate, checked against a budget before it starts.
target_sources(decant_io PRIVATE memory_budget.cpp)
