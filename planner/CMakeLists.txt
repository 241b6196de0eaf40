# decant_planner: robot kinematics, energies, streamline analysis, the optimizer adapter,
# the loop. Links decant_engine (and through it decant_kernels); never io or tools.
add_library(decant_planner
  trajectory.cpp
  streamline_analysis.cpp
  robot_model.cpp
  collision_spheres.cpp
  vdb_distance_field.cpp
  container_shapes.cpp
  container_analysis.cpp
)
target_include_directories(decant_planner PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(decant_planner
  PUBLIC decant_engine
  PRIVATE decant_warnings NLopt::nlopt)
# Trajectory optimization (issue 6): energies, constraint families, the NLopt adapter.
target_sources(decant_planner PRIVATE
  problem.cpp energies/trajectory_kinematics.cpp energies/smooth.cpp energies/trust_region.cpp energies/obstacle.cpp
  energies/pouring.cpp energies/tilt.cpp energies/constraints.cpp nlopt_adapter.cpp optimizer.cpp
  initialization.cpp energies/guidance.cpp acceptance.cpp planning_loop.cpp hint_target.cpp)
