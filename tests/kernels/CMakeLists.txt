decant_add_test_executable(decant_kernels_tests
  SOURCES
    finite_test.cpp
  LIBS decant_kernels)
