# Google Benchmark programs (built, never run by the tests). Run them from a Release build:
#   build/bench/decant_kernels_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only
add_executable(decant_kernels_bench kernels_bench.cpp)
target_link_libraries(decant_kernels_bench PRIVATE decant_kernels benchmark::benchmark decant_warnings)
# The liquid engine: one benchmark per kernel on the reference dam break (issue 3).
add_executable(decant_engine_bench engine_bench.cpp)
target_link_libraries(decant_engine_bench PRIVATE decant_engine benchmark::benchmark decant_warnings)
# The planner: energies, constraint families and the two-pass initialization (issue 6).
add_executable(decant_planner_bench planner_bench.cpp)
target_link_libraries(decant_planner_bench PRIVATE decant_io decant_planner benchmark::benchmark decant_warnings)
target_compile_definitions(decant_planner_bench PRIVATE DECANT_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
# The implicit viscosity solve: PCG iterations and time against mu and voxel size (issue 4).
add_executable(decant_viscosity_bench viscosity_bench.cpp)
target_link_libraries(decant_viscosity_bench PRIVATE decant_engine benchmark::benchmark decant_warnings)
# The streamline analysis of a pass: time per frame and bytes held per particle (issue 7).
add_executable(decant_streamline_bench streamline_bench.cpp)
target_link_libraries(decant_streamline_bench PRIVATE decant_planner benchmark::benchmark decant_warnings)
# One pass of a pouring scene, step by step (Table 2's step and pass figures; leaks).
add_executable(decant_pour_bench pour_bench.cpp)
target_link_libraries(decant_pour_bench PRIVATE decant_io decant_planner TBB::tbb decant_warnings)
