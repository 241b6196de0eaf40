decant_add_test_executable(decant_tools_tests
  SOURCES
    cli_test.cpp
  LIBS decant_io)
target_compile_definitions(decant_tools_tests PRIVATE DECANT_EXE="$<TARGET_FILE:decant>")
add_dependencies(decant_tools_tests decant)
