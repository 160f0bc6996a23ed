add_executable(planning_tamp_tests test_plan.cpp test_assembly_planner.cpp)
target_link_libraries(planning_tamp_tests
  PRIVATE twinsert::planning_tamp twinsert::core twinsert_warnings GTest::gtest_main)
target_compile_definitions(planning_tamp_tests PRIVATE TWINSERT_ASSETS_DIR="${TWINSERT_ASSETS_DIR}")
gtest_discover_tests(planning_tamp_tests DISCOVERY_TIMEOUT 120)
