decant_add_test_executable(decant_engine_tests
  SOURCES
    version_test.cpp
  LIBS decant_engine)
