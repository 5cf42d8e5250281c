find_package(GTest REQUIRED)

add_executable(drumseg_tests
  test_main.cpp
  test_geometry.cpp
  test_config.cpp
  test_initial_state.cpp
  test_cli.cpp
  test_multigrid.cpp
  test_rheology.cpp
  test_viscosity.cpp
  test_flow.cpp
  test_runtime.cpp
  test_transport.cpp
  test_kinematic.cpp
  test_simulation.cpp
  test_refined_transport.cpp
  test_output.cpp
)
target_link_libraries(drumseg_tests PRIVATE drumseg_core drumseg_synthetic GTest::gtest)
target_compile_definitions(drumseg_tests PRIVATE
  DRUMSEG_SOURCE_DIR="${CMAKE_SOURCE_DIR}" DRUMSEG_BINARY="$<TARGET_FILE:drumseg>")
add_dependencies(drumseg_tests drumseg)
include(GoogleTest)
# Discover at test time, so a CUDA build compiles its tests on a machine without a GPU.
# Labels: `fast` = the unit tests (GoogleTest, under a minute on two cores),
# `slow` = the end-to-end scripts that run the executable
# (ctest -L fast, ctest -L slow; plain ctest runs all).
gtest_discover_tests(drumseg_tests DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
                     PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2" LABELS fast)

add_test(NAME run_outputs
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_outputs.sh $<TARGET_FILE:drumseg> ${CMAKE_SOURCE_DIR}
                 ${CMAKE_CURRENT_BINARY_DIR}/run_outputs)
add_test(NAME shear_cell
         COMMAND ${CMAKE_SOURCE_DIR}/tools/verify_shear_cell.sh $<TARGET_FILE:drumseg>
                 ${CMAKE_CURRENT_BINARY_DIR}/shear_cell)
add_test(NAME restart
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/restart.sh $<TARGET_FILE:drumseg> ${CMAKE_SOURCE_DIR}
                 ${CMAKE_CURRENT_BINARY_DIR}/restart)
set_tests_properties(restart PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=1")
add_test(NAME batch
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/batch.sh $<TARGET_FILE:drumseg> ${CMAKE_SOURCE_DIR}
                 ${CMAKE_CURRENT_BINARY_DIR}/batch)
add_test(NAME resolution_study
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/resolution_study.sh $<TARGET_FILE:drumseg> ${CMAKE_SOURCE_DIR}
                 ${CMAKE_CURRENT_BINARY_DIR}/resolution_study)
add_test(NAME movie
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/movie.sh $<TARGET_FILE:drumseg> ${CMAKE_SOURCE_DIR}
                 ${CMAKE_CURRENT_BINARY_DIR}/movie)
set_tests_properties(movie PROPERTIES SKIP_RETURN_CODE 77)
add_test(NAME bench_state
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/bench_state.sh $<TARGET_FILE:drumseg> ${CMAKE_SOURCE_DIR}
                 ${CMAKE_CURRENT_BINARY_DIR}/bench_state)
set_tests_properties(run_outputs shear_cell restart batch resolution_study movie bench_state
                     PROPERTIES LABELS slow)
