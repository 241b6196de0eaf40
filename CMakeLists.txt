cmake_minimum_required(VERSION 3.25)
project(decant VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Robot pouring planner with a FLIP liquid simulation in the loop")

# --- language and warnings ----------------------------------------------------------------
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_C_STANDARD 99)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)   # the C API is a shared library over the layers
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(DECANT_WERROR "Treat compiler warnings as errors" ON)
option(DECANT_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(DECANT_TSAN "Build with ThreadSanitizer" OFF)
option(DECANT_BUILD_BENCH "Build the Google Benchmark programs in bench/" ON)
option(DECANT_FUZZ "libFuzzer targets of the parsers in bench/fuzz (needs clang; bench/fuzz/run)" OFF)

# Position-independent code (the layers are shared libraries) lets GCC assume that any
# exported function may be interposed at load time, so it neither inlines nor calls
# directly a library's own non-inline functions, and every call between two files of one
# library goes through the PLT. decant's libraries are never interposed:
# -fno-semantic-interposition gives back the inlining within a file and
# -Bsymbolic-functions binds the calls within a library at link time. Neither changes
# arithmetic (the x86-64 baseline has no FMA to contract into, and inlining keeps each
# operation's rounding): the dam break's and the cup's state hashes are unchanged. Measured
# (session 10, alternating with the build without them): cup mu 0.5, 1500 steps, median
# step 29.3 / 29.6 -> 28.0 / 28.2 ms, CPU per step 58.0 / 58.7 -> 55.2 / 56.1 ms (the pass
# wall 55.6 s either way); dam break 2 threads, 6 pairs, 22.3 -> 22.0 ms (medians).
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  add_compile_options(-fno-semantic-interposition)
endif()
string(APPEND CMAKE_SHARED_LINKER_FLAGS " -Wl,-Bsymbolic-functions")

add_library(decant_warnings INTERFACE)
target_compile_options(decant_warnings INTERFACE -Wall -Wextra $<$<BOOL:${DECANT_WERROR}>:-Werror>)
if(DECANT_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
# Sanitizer builds compile at -O1 with line tables (-g1), whatever the build type: -O1 is
# the optimisation ASan is usually run at (reports keep their frames), and GCC 12 at -O3
# with instrumentation is slow to compile (io/vdb_frames.cpp alone took 6.8 min). These
# options come after CMAKE_CXX_FLAGS_RELEASE on the command line, so they win.
# Measured build times: README, "Reliability".
option(DECANT_SANITIZE_O1 "Sanitizer builds at -O1 -g1 (OFF: the build type's flags)" ON)
if((DECANT_SANITIZE OR DECANT_TSAN) AND DECANT_SANITIZE_O1)
  add_compile_options(-O1 -g1)
endif()
# GCC 12 at -O3 with sanitizers warns "may be used uninitialized" inside libstdc++'s
# std::regex and std::function (a known false positive: the instrumentation hides the
# initialisation from its flow analysis); with -Werror that stopped the ASan build in
# io/vdb_frames.cpp. Only the sanitizer builds drop that one warning.
if((DECANT_SANITIZE OR DECANT_TSAN) AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(decant_warnings INTERFACE -Wno-maybe-uninitialized)
endif()
if(DECANT_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

# --- dependencies: Debian's packages only, nothing is fetched -----------------------------
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(TBB REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenVDB REQUIRED)          # warns about a missing PyImath: harmless
find_package(NLopt REQUIRED)
find_package(urdfdom REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(tinyobjloader REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)
find_path(STB_INCLUDE_DIR stb/stb_image_write.h REQUIRED)

# --- layers: arrows point down only (tools -> planner -> engine -> kernels; io beside) -----
add_subdirectory(kernels)
add_subdirectory(engine)
add_subdirectory(planner)
add_subdirectory(io)
add_subdirectory(tools)

enable_testing()
include(GoogleTest)
include(cmake/DecantTests.cmake)
add_subdirectory(tests)
if(DECANT_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(DECANT_FUZZ)
  add_subdirectory(bench/fuzz)
endif()
