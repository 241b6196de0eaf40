# decant_add_test_executable(NAME SOURCES... LIBS ...)
#
# One GoogleTest executable per source folder. ctest labels come from the suite name:
# a suite whose name contains "Slow" is labelled `slow` (only `tools/test --all` runs it),
# one whose name contains "Scene" is labelled `scene`, every other suite `unit`.
function(decant_add_test_executable name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest_main decant_warnings)
  target_compile_definitions(${name} PRIVATE
    DECANT_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data"
    DECANT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(${name} TEST_FILTER "-*Scene*.*:*Slow*.*"
                       PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)
  gtest_discover_tests(${name} TEST_FILTER "*Scene*.*-*Slow*.*"
                       PROPERTIES LABELS scene DISCOVERY_TIMEOUT 60)
  gtest_discover_tests(${name} TEST_FILTER "*Slow*.*"
                       PROPERTIES LABELS slow DISCOVERY_TIMEOUT 60)
endfunction()
