# Motion planning for one arm in the collision world: RRT-Connect (OMPL) in joint space, path
# validation, straight-line Cartesian moves and trapezoidal time parameterization.
add_library(twinsert_planning_motion
  src/arm_limits.cpp
  src/rrt_connect.cpp
  src/path_validation.cpp
  src/trajectory.cpp
  src/linear_move.cpp
  src/clearance.cpp)
add_library(twinsert::planning_motion ALIAS twinsert_planning_motion)
target_include_directories(twinsert_planning_motion PUBLIC include)
target_link_libraries(twinsert_planning_motion
  PUBLIC twinsert::planning_collision twinsert::core
  PRIVATE twinsert_ompl twinsert_warnings)

if(TWINSERT_BUILD_TESTS)
  add_executable(planning_motion_tests
    tests/test_rrt_connect.cpp
    tests/test_trajectory.cpp
    tests/test_linear_move.cpp
    tests/test_clearance.cpp)
  target_link_libraries(planning_motion_tests
    PRIVATE twinsert::planning_motion twinsert::planning_collision twinsert::core twinsert_warnings GTest::gtest_main)
  target_compile_definitions(planning_motion_tests PRIVATE TWINSERT_ASSETS_DIR="${TWINSERT_ASSETS_DIR}")
  gtest_discover_tests(planning_motion_tests DISCOVERY_TIMEOUT 60)
endif()
