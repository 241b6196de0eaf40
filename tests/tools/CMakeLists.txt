decant_add_test_executable(decant_tools_tests
  SOURCES
    cli_test.cpp
    scene_cli_test.cpp
    plan_cli_test.cpp
    scale_cli_test.cpp
    bad_input_cli_test.cpp
    plan_resume_test.cpp
  LIBS decant_io)
target_compile_definitions(decant_tools_tests PRIVATE DECANT_EXE="$<TARGET_FILE:decant>")
add_dependencies(decant_tools_tests decant)

# The C API from C99 and from Python's ctypes (tests/tools/c_api_test.{c,py}).
add_executable(decant_c_api_test c_api_test.c)
set_target_properties(decant_c_api_test PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(decant_c_api_test PRIVATE -Wall -Wextra -pedantic $<$<BOOL:${DECANT_WERROR}>:-Werror>)
target_link_libraries(decant_c_api_test PRIVATE decant_c m)
add_test(NAME CApi.C99Client COMMAND decant_c_api_test)
find_program(DECANT_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(DECANT_PYTHON3)
  add_test(NAME CApi.PythonCtypesClient
           COMMAND ${DECANT_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/c_api_test.py $<TARGET_FILE:decant_c>)
  set_tests_properties(CApi.PythonCtypesClient PROPERTIES LABELS unit)
endif()
set_tests_properties(CApi.C99Client PROPERTIES LABELS unit)
add_executable(decant_example_simulate_box ${PROJECT_SOURCE_DIR}/tools/examples/simulate_box.c)
target_link_libraries(decant_example_simulate_box PRIVATE decant_c)

# The C and Python clients against the CLI on tests/data/scenes/small_pour.json: the fixture
# runs the CLI once (tests/tools/cli_reference.sh), the clients compare what they get through
# the API with its files; `decant render` draws its frames (tests/tools/render_cli_test.py).
add_executable(decant_frame_dump frame_dump.cpp)
target_link_libraries(decant_frame_dump PRIVATE decant_io decant_warnings)
set(DECANT_SMALL_POUR ${PROJECT_SOURCE_DIR}/tests/data/scenes/small_pour.json)
set(DECANT_CLI_REFERENCE ${CMAKE_CURRENT_BINARY_DIR}/cli_reference)
add_test(NAME CApi.CliReferenceScene
         COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/cli_reference.sh $<TARGET_FILE:decant>
                 $<TARGET_FILE:decant_frame_dump> ${DECANT_SMALL_POUR} ${DECANT_CLI_REFERENCE})
set_tests_properties(CApi.CliReferenceScene PROPERTIES LABELS scene FIXTURES_SETUP c_api_cli_reference)
add_test(NAME CApi.C99ClientScene COMMAND decant_c_api_test ${DECANT_SMALL_POUR} ${DECANT_CLI_REFERENCE})
set_tests_properties(CApi.C99ClientScene PROPERTIES LABELS scene FIXTURES_REQUIRED c_api_cli_reference)
if(DECANT_PYTHON3)
  add_test(NAME CApi.PythonCtypesClientScene
           COMMAND ${DECANT_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/c_api_test.py $<TARGET_FILE:decant_c>
                   ${DECANT_SMALL_POUR} ${DECANT_CLI_REFERENCE})
  set_tests_properties(CApi.PythonCtypesClientScene PROPERTIES LABELS scene FIXTURES_REQUIRED c_api_cli_reference)
  add_test(NAME RenderCli.FramesScene
           COMMAND ${DECANT_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/render_cli_test.py $<TARGET_FILE:decant>
                   ${DECANT_CLI_REFERENCE}/pour ${CMAKE_CURRENT_BINARY_DIR}/render_cli)
  set_tests_properties(RenderCli.FramesScene PROPERTIES LABELS scene FIXTURES_REQUIRED c_api_cli_reference)
endif()
add_dependencies(decant_tools_tests decant_frame_dump decant_c_api_test decant_c)
target_sources(decant_tools_tests PRIVATE simulate_cli_test.cpp)
# decant bench paper and decant converge (issue 8); the surface distance of converge.
target_sources(decant_tools_tests PRIVATE bench_paper_cli_test.cpp converge_cli_test.cpp surface_distance_test.cpp
                                          ${PROJECT_SOURCE_DIR}/tools/surface_distance.cpp)

# Python loads the sanitized libdecant_c.so into an uninstrumented interpreter: the ASan
# runtime must come first (LD_PRELOAD), and LeakSanitizer is off for these two tests (the
# interpreter's own allocations at exit are reported as leaks; the C client, which runs the
# same calls, keeps it on). libstdc++ is preloaded right after it: the interpreter does not
# link it, so when ASan starts it finds no __cxa_throw to intercept, and the first C++
# exception thrown inside the library ("CHECK failed: real___cxa_throw != 0", seen in the
# first complete --sanitize run, 2026-12-13) aborted the client.
if(DECANT_SANITIZE AND DECANT_PYTHON3)
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libasan.so
                  OUTPUT_VARIABLE DECANT_LIBASAN OUTPUT_STRIP_TRAILING_WHITESPACE)
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libstdc++.so.6
                  OUTPUT_VARIABLE DECANT_LIBSTDCXX OUTPUT_STRIP_TRAILING_WHITESPACE)
  set_tests_properties(CApi.PythonCtypesClient CApi.PythonCtypesClientScene PROPERTIES
                       ENVIRONMENT "LD_PRELOAD=${DECANT_LIBASAN}:${DECANT_LIBSTDCXX};ASAN_OPTIONS=detect_leaks=0:abort_on_error=1")
endif()
