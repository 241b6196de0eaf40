decant_add_test_executable(decant_tools_tests
  SOURCES
    cli_test.cpp
    scene_cli_test.cpp
    plan_cli_test.cpp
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
