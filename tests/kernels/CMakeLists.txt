decant_add_test_executable(decant_kernels_tests
  SOURCES
    finite_test.cpp
    parallel_phases_test.cpp
    level_set_test.cpp
    mesh_level_set_test.cpp
    pressure_test.cpp
    rigid_test.cpp
    solids_test.cpp
    stencil_multigrid_test.cpp
    sparse_grid_test.cpp
    transfer_test.cpp
    viscosity_solve_test.cpp
  LIBS decant_kernels)
