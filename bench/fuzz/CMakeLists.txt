# libFuzzer targets for the input parsers (issue 10): the scene JSON (io::parse_scene), the
# URDF path (io::load_urdf) and the mesh loader (io::load_mesh). Needs clang (Debian's
# clang-14 + libclang-rt-14-dev).
#
# Only the io sources a fuzzer exercises are compiled here, with -fsanitize=fuzzer,address,
# undefined (coverage guides the fuzzer through them); the layers below (planner, engine,
# kernels: OpenVDB-heavy, ~30 min to build on 2 cores) are linked as they are. Two ways:
#   - standalone (what bench/fuzz/run does):
#       cmake -S bench/fuzz -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ -DDECANT_BUILD=build-rel
#     links the shared libraries of an existing Release build (GCC and clang share libstdc++);
#   - inside the main project: cmake -DDECANT_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++ builds
#     everything with clang and links the in-tree decant_planner.
cmake_minimum_required(VERSION 3.25)
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  project(decant_fuzz LANGUAGES C CXX)
  set(CMAKE_CXX_STANDARD 20)
  set(CMAKE_CXX_STANDARD_REQUIRED ON)
  set(CMAKE_CXX_EXTENSIONS OFF)
  set(DECANT_FUZZ_STANDALONE ON)
  get_filename_component(DECANT_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
else()
  set(DECANT_FUZZ_STANDALONE OFF)
  set(DECANT_ROOT "${PROJECT_SOURCE_DIR}")
endif()
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "bench/fuzz: libFuzzer needs clang (-DCMAKE_CXX_COMPILER=clang++), found ${CMAKE_CXX_COMPILER_ID}")
endif()

if(DECANT_FUZZ_STANDALONE)
  set(DECANT_BUILD "" CACHE PATH "A Release build of decant whose shared libraries the fuzzers link")
  if(NOT EXISTS "${DECANT_BUILD}/planner/libdecant_planner.so")
    message(FATAL_ERROR "bench/fuzz: -DDECANT_BUILD=DIR must hold a build of decant_planner "
                        "(${DECANT_BUILD}/planner/libdecant_planner.so not found)")
  endif()
  list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
  find_package(TBB REQUIRED)
  find_package(Eigen3 3.4 REQUIRED NO_MODULE)
  find_package(OpenVDB REQUIRED)
  find_package(urdfdom REQUIRED)
  find_package(spdlog REQUIRED)
  find_package(nlohmann_json 3.10 REQUIRED)
  find_package(tinyobjloader REQUIRED)
  add_library(decant_fuzz_layers INTERFACE)
  target_include_directories(decant_fuzz_layers INTERFACE "${DECANT_ROOT}")
  target_link_libraries(decant_fuzz_layers INTERFACE
    "${DECANT_BUILD}/planner/libdecant_planner.so" "${DECANT_BUILD}/engine/libdecant_engine.so"
    "${DECANT_BUILD}/kernels/libdecant_kernels.so" TBB::tbb Eigen3::Eigen OpenVDB::openvdb)
else()
  add_library(decant_fuzz_layers INTERFACE)
  target_link_libraries(decant_fuzz_layers INTERFACE decant_planner)
endif()

set(DECANT_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g -O1)
# The io sources under test, instrumented once for all three targets.
add_library(decant_fuzz_io STATIC
  ${DECANT_ROOT}/io/scene.cpp ${DECANT_ROOT}/io/urdf_loader.cpp ${DECANT_ROOT}/io/mesh_loader.cpp
  ${DECANT_ROOT}/io/atomic_file.cpp)
target_compile_options(decant_fuzz_io PRIVATE -fsanitize=fuzzer-no-link,address,undefined
                       -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g -O1)
target_link_libraries(decant_fuzz_io PUBLIC decant_fuzz_layers nlohmann_json::nlohmann_json
                      urdfdom::urdfdom_model spdlog::spdlog tinyobjloader::tinyobjloader_double)
set_target_properties(decant_fuzz_io PROPERTIES POSITION_INDEPENDENT_CODE ON)

foreach(t scene urdf mesh)
  add_executable(fuzz_${t} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_${t}.cpp)
  target_compile_options(fuzz_${t} PRIVATE ${DECANT_FUZZ_FLAGS})
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(fuzz_${t} PRIVATE decant_fuzz_io)
  if(DECANT_FUZZ_STANDALONE)
    set_target_properties(fuzz_${t} PROPERTIES BUILD_RPATH
      "${DECANT_BUILD}/planner;${DECANT_BUILD}/engine;${DECANT_BUILD}/kernels")
  endif()
endforeach()
