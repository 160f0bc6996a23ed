add_executable(server_tests test_address.cpp test_mock_cell.cpp test_jobs.cpp test_server_socket.cpp
                            test_server_hardening.cpp test_viewer_port.cpp)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/test_insert_request.cpp)
  target_sources(server_tests PRIVATE test_insert_request.cpp)
endif()
target_link_libraries(server_tests PRIVATE twinsert::server twinsert::core_testkit twinsert_warnings GTest::gtest_main)
target_compile_definitions(server_tests PRIVATE TWINSERT_ASSETS_DIR="${TWINSERT_ASSETS_DIR}")
gtest_discover_tests(server_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 60)

# End-to-end tests: the real executable on an ephemeral loopback port, driven by the Python client.
find_package(Python3 COMPONENTS Interpreter REQUIRED)
add_test(NAME server_python_integration
  COMMAND ${Python3_EXECUTABLE} -m unittest discover -s ${CMAKE_CURRENT_SOURCE_DIR}/python -p "test_*.py" -v
  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set_tests_properties(server_python_integration PROPERTIES TIMEOUT 300
  ENVIRONMENT "TWINSERT_SERVER=$<TARGET_FILE:twinsert-server>;PYTHONPATH=${CMAKE_SOURCE_DIR}/clients/python")

# The whole assembly job on the twin through the server (plan + execute): minutes of wall time.
add_test(NAME server_python_assembly_job
  COMMAND ${Python3_EXECUTABLE} -m unittest discover -s ${CMAKE_CURRENT_SOURCE_DIR}/python_assembly -p "test_*.py" -v
  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set_tests_properties(server_python_assembly_job PROPERTIES TIMEOUT 1500
  ENVIRONMENT "TWINSERT_SERVER=$<TARGET_FILE:twinsert-server>;PYTHONPATH=${CMAKE_SOURCE_DIR}/clients/python")

# Load and fault clients (a child server process, paced well-behaved clients, hostile clients),
# shared by the soak test below and bench/bench_server.cpp.
add_library(twinsert_loadclient STATIC load/load_client.cpp load/host_stall_probe.cpp)
add_library(twinsert::loadclient ALIAS twinsert_loadclient)
target_include_directories(twinsert_loadclient PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/load)
target_link_libraries(twinsert_loadclient PUBLIC twinsert::protocol Threads::Threads PRIVATE twinsert_warnings)

# Soak and fault test (issue 15): the real executable on the paced twin under load and attack,
# about 10 s. Serial: its figures (missed cycles, RSS) must not compete with other tests for CPU.
add_executable(server_soak_test test_soak.cpp)
target_link_libraries(server_soak_test PRIVATE twinsert::loadclient twinsert_warnings GTest::gtest_main)
target_compile_definitions(server_soak_test PRIVATE TWINSERT_SERVER_EXE="$<TARGET_FILE:twinsert-server>")
add_dependencies(server_soak_test twinsert-server)
add_test(NAME server_soak COMMAND server_soak_test)
set_tests_properties(server_soak PROPERTIES RUN_SERIAL TRUE TIMEOUT 120)
