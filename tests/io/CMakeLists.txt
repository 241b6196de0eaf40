decant_add_test_executable(decant_io_tests
  SOURCES
    atomic_file_test.cpp
    trajectory_io_test.cpp
    png_test.cpp
    plot_test.cpp
    render_test.cpp
    vdb_frames_test.cpp
    urdf_loader_test.cpp
    scene_test.cpp
    mesh_loader_test.cpp
  LIBS decant_io)
target_link_libraries(decant_io_tests PRIVATE urdfdom::urdfdom_model)
# Trajectory optimization (issue 6): scene tests of the two-pass initialization.
target_sources(decant_io_tests PRIVATE scene_to_problem_test.cpp)
# Reliability (issue 10): one case per bad-input defect, the memory budget.
target_sources(decant_io_tests PRIVATE bad_input_test.cpp plan_record_io_test.cpp)
# Planning loop (issue 7): refinement on a real scene.
target_sources(decant_io_tests PRIVATE refinement_scene_test.cpp)
