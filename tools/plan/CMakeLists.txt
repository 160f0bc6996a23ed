# The whole assembly job on the twin without the server (plan, execute, insert), and the
# twinsert-plan CLI that plans (and with --execute runs) it from seeded random table poses.
add_library(twinsert_assembly_run src/assembly_run.cpp)
target_include_directories(twinsert_assembly_run PUBLIC include)
target_link_libraries(twinsert_assembly_run PUBLIC twinsert::planning_tamp twinsert::twin twinsert::compliance
                      PRIVATE twinsert_warnings)

add_executable(twinsert-plan src/main.cpp)
target_link_libraries(twinsert-plan PRIVATE twinsert_assembly_run nlohmann_json::nlohmann_json twinsert_warnings)
target_compile_definitions(twinsert-plan PRIVATE TWINSERT_ASSETS_DIR="${TWINSERT_ASSETS_DIR}")

if(TWINSERT_BUILD_TESTS)
  add_executable(assembly_run_tests tests/test_assembly_run.cpp)
  target_link_libraries(assembly_run_tests PRIVATE twinsert_assembly_run twinsert_warnings GTest::gtest_main)
  target_compile_definitions(assembly_run_tests PRIVATE TWINSERT_ASSETS_DIR="${TWINSERT_ASSETS_DIR}")
  gtest_discover_tests(assembly_run_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endif()
