# The end-to-end benchmark of the whole assembly job through the server (issue 19): an in-process
# server on the twin and a TCP client per worker; twinsert-plan is its command line.
add_library(twinsert_assembly_benchmark src/assembly_benchmark.cpp)
target_include_directories(twinsert_assembly_benchmark PUBLIC include)
target_link_libraries(twinsert_assembly_benchmark PUBLIC twinsert::protocol
                      PRIVATE twinsert::server twinsert::ur twinsert_insertion_trials twinsert_warnings Threads::Threads)

add_executable(twinsert-plan src/main.cpp)
target_link_libraries(twinsert-plan PRIVATE twinsert_assembly_benchmark twinsert::core twinsert::compliance
                      twinsert_warnings)
target_compile_definitions(twinsert-plan PRIVATE TWINSERT_ASSETS_DIR="${TWINSERT_ASSETS_DIR}")

if(TWINSERT_BUILD_TESTS)
  add_executable(assembly_benchmark_tests tests/test_assembly_benchmark.cpp)
  target_link_libraries(assembly_benchmark_tests PRIVATE twinsert_assembly_benchmark twinsert_warnings GTest::gtest_main)
  add_dependencies(assembly_benchmark_tests twinsert-plan)
  target_compile_definitions(assembly_benchmark_tests PRIVATE TWINSERT_PLAN_EXE="$<TARGET_FILE:twinsert-plan>")
  gtest_discover_tests(assembly_benchmark_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endif()
