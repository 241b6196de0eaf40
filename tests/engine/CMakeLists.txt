decant_add_test_executable(decant_engine_tests
  SOURCES
    version_test.cpp
    simulator_test.cpp
    moving_solids_test.cpp
    viscosity_test.cpp
    step_control_test.cpp
    flip_stability_test.cpp
  LIBS decant_engine)
# Numerical faults counted and reported (issue 10).
target_sources(decant_engine_tests PRIVATE faults_test.cpp)
