decant_add_test_executable(decant_kernels_tests
  SOURCES
    finite_test.cpp
    mesh_level_set_test.cpp
  LIBS decant_kernels)
