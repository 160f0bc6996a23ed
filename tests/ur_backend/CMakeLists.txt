# UrCell against twinsert-ursim over loopback sockets (docs/ur.md): the Cell conformance suite,
# start-up and fault tests, and the server's end-to-end jobs on the UR backend.
add_executable(ur_backend_tests test_ur_cell_conformance.cpp test_ur_cell_faults.cpp test_ur_server.cpp
                                test_mirror.cpp)
target_link_libraries(ur_backend_tests PRIVATE twinsert::ur twinsert_ursim twinsert::server twinsert::core_testkit
                                               twinsert::planning_collision twinsert::planning_tamp
                                               twinsert_warnings GTest::gtest_main)
target_compile_definitions(ur_backend_tests PRIVATE TWINSERT_ASSETS_DIR="${TWINSERT_ASSETS_DIR}")
target_include_directories(ur_backend_tests PRIVATE ${PROJECT_SOURCE_DIR}/server/tests)
gtest_discover_tests(ur_backend_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
