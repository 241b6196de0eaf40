# One test executable per source folder (tests mirror the sources).
add_subdirectory(kernels)
add_subdirectory(engine)
add_subdirectory(planner)
add_subdirectory(io)
add_subdirectory(tools)
