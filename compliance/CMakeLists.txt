# compliance/: insertion controllers on the Cell interface. Depends on core only (no Bullet, no
# sockets), so a controller proven on the twin runs unchanged on the real cell.
add_library(twinsert_compliance src/search_math.cpp src/insertion.cpp src/parameters.cpp src/trace.cpp src/yaw_command.cpp
                               src/search.cpp src/paper_spiral.cpp src/guided_path.cpp src/guided_spiral.cpp
                               src/hop_search.cpp src/insertion_phase.cpp src/retract.cpp)
add_library(twinsert::compliance ALIAS twinsert_compliance)
target_include_directories(twinsert_compliance PUBLIC include)
target_link_libraries(twinsert_compliance PUBLIC twinsert::core nlohmann_json::nlohmann_json PRIVATE twinsert_warnings)

if(TWINSERT_BUILD_TESTS)
  add_executable(compliance_tests tests/test_search_math.cpp tests/test_insertion.cpp tests/test_parameters.cpp
                                 tests/test_trace.cpp tests/test_phases.cpp)
  # test_phases checks the phase objects, which are private to the library.
  target_include_directories(compliance_tests PRIVATE src)
  target_link_libraries(compliance_tests PRIVATE twinsert::compliance twinsert_warnings GTest::gtest_main
                                                 nlohmann_json::nlohmann_json)
  gtest_discover_tests(compliance_tests DISCOVERY_TIMEOUT 60)
endif()
