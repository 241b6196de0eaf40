# decant_kernels: data-parallel kernels on OpenVDB grids and particle arrays.
# Includes no engine, planner or io header.
add_library(decant_kernels
  finite.cpp
  triangle_mesh.cpp
  mesh_level_set.cpp
  level_set.cpp
  parallel_phases.cpp
  pressure.cpp
  seed.cpp
  solid_node_cache.cpp
  solids.cpp
  stencil_multigrid.cpp
  sparse_grid.cpp
  transfer.cpp
  viscosity_solve.cpp
)
target_include_directories(decant_kernels PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(decant_kernels
  PUBLIC TBB::tbb Eigen3::Eigen OpenVDB::openvdb
  PRIVATE decant_warnings)
