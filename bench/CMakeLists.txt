# Google Benchmark programs (built, never run by the tests). Run them from a Release build:
#   build/bench/decant_kernels_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only
add_executable(decant_kernels_bench kernels_bench.cpp)
target_link_libraries(decant_kernels_bench PRIVATE decant_kernels benchmark::benchmark decant_warnings)
