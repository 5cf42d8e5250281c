find_package(GTest REQUIRED)

add_executable(drumseg_tests
  test_main.cpp
  test_geometry.cpp
  test_config.cpp
  test_initial_state.cpp
)
target_link_libraries(drumseg_tests PRIVATE drumseg_core GTest::gtest)
target_compile_definitions(drumseg_tests PRIVATE
  DRUMSEG_SOURCE_DIR="${CMAKE_SOURCE_DIR}" DRUMSEG_BINARY="$<TARGET_FILE:drumseg>")
add_dependencies(drumseg_tests drumseg)
include(GoogleTest)
gtest_discover_tests(drumseg_tests DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2")
