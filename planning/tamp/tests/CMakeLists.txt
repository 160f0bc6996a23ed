add_executable(planning_tamp_tests test_plan.cpp test_assembly_planner.cpp test_grasp_sequence_search.cpp
  test_regrasp_graph.cpp test_edge_realizer.cpp)
target_link_libraries(planning_tamp_tests
  PRIVATE twinsert::planning_tamp twinsert::core twinsert_warnings GTest::gtest_main)
target_compile_definitions(planning_tamp_tests PRIVATE TWINSERT_ASSETS_DIR="${TWINSERT_ASSETS_DIR}")
# The planner's pieces (regrasp graph, search, edge realizer) are tested through their internal headers.
target_include_directories(planning_tamp_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../src)
gtest_discover_tests(planning_tamp_tests DISCOVERY_TIMEOUT 120)
