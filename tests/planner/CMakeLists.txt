decant_add_test_executable(decant_planner_tests
  SOURCES
    trajectory_test.cpp
    streamline_analysis_test.cpp
    guidance_test.cpp
    planning_loop_test.cpp
    acceptance_test.cpp
    robot_model_test.cpp
    collision_spheres_test.cpp
    vdb_distance_field_test.cpp
    container_analysis_test.cpp
  LIBS decant_planner)
# Trajectory optimization (issue 6).
target_sources(decant_planner_tests PRIVATE energies_test.cpp nlopt_adapter_test.cpp optimizer_test.cpp
  hint_target_test.cpp)
