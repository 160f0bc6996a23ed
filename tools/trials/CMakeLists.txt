# Seeded insertion trials on the twin (issue 5's trial benchmark) and the twinsert-trials CLI.
add_library(twinsert_insertion_trials src/insertion_trials.cpp)
target_include_directories(twinsert_insertion_trials PUBLIC include)
target_link_libraries(twinsert_insertion_trials PUBLIC twinsert::twin twinsert::compliance nlohmann_json::nlohmann_json
                      PRIVATE twinsert_warnings Threads::Threads)

add_executable(twinsert-trials src/main.cpp)
target_link_libraries(twinsert-trials PRIVATE twinsert_insertion_trials twinsert_warnings nlohmann_json::nlohmann_json)
target_compile_definitions(twinsert-trials PRIVATE TWINSERT_ASSETS_DIR="${TWINSERT_ASSETS_DIR}")

if(TWINSERT_BUILD_TESTS)
  add_executable(insertion_trials_tests tests/test_insertion_trials.cpp)
  target_link_libraries(insertion_trials_tests PRIVATE twinsert_insertion_trials twinsert_warnings GTest::gtest_main
                                                       nlohmann_json::nlohmann_json)
  target_compile_definitions(insertion_trials_tests PRIVATE TWINSERT_ASSETS_DIR="${TWINSERT_ASSETS_DIR}")
  gtest_discover_tests(insertion_trials_tests DISCOVERY_TIMEOUT 60)
  find_package(Python3 COMPONENTS Interpreter REQUIRED)
  # compare_trials.py, and the trace CSV read back by the Python client's plot tool.
  add_test(NAME trials_python
           COMMAND ${Python3_EXECUTABLE} -m unittest discover -s ${CMAKE_CURRENT_SOURCE_DIR}/tests -p "test_*.py" -v)
  set_tests_properties(trials_python PROPERTIES TIMEOUT 300
    ENVIRONMENT "TWINSERT_TRIALS=$<TARGET_FILE:twinsert-trials>;PYTHONPATH=${CMAKE_SOURCE_DIR}/clients/python")
endif()
