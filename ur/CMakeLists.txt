# ur/: the physical UR3 cell's protocols (docs/ur.md). This layer is codecs only, one protocol per
# file: bytes in, typed messages out, and back; no sockets (the clients and the UrCell backend
# build on it). No UR client library is packaged for Debian 12, so these are ours.
find_package(Threads REQUIRED)
add_library(twinsert_ur
  src/rtde.cpp
  src/reverse_interface.cpp
  src/dashboard.cpp
  src/robotiq.cpp
  src/ft300.cpp
  src/modes.cpp
  src/control_script.cpp
  src/tcp.cpp
  src/ur_config.cpp
  src/rtde_client.cpp
  src/clients.cpp
  src/ur_cell.cpp
  src/realtime.cpp)
add_library(twinsert::ur ALIAS twinsert_ur)
target_include_directories(twinsert_ur PUBLIC include)
target_link_libraries(twinsert_ur PUBLIC twinsert::core twinsert::protocol PRIVATE twinsert_warnings nlohmann_json::nlohmann_json Threads::Threads)

if(TWINSERT_BUILD_TESTS)
  add_executable(ur_tests tests/test_rtde.cpp tests/test_reverse_interface.cpp tests/test_dashboard.cpp
                          tests/test_robotiq.cpp tests/test_ft300.cpp tests/test_control_script.cpp
                          tests/test_tcp.cpp tests/test_ur_config.cpp tests/test_clients.cpp)
  target_link_libraries(ur_tests PRIVATE twinsert::ur twinsert_warnings GTest::gtest_main nlohmann_json::nlohmann_json)
  target_compile_definitions(ur_tests PRIVATE TWINSERT_ASSETS_DIR="${TWINSERT_ASSETS_DIR}")
  gtest_discover_tests(ur_tests DISCOVERY_TIMEOUT 60)
endif()

# libFuzzer target for the protocol decoders (fuzz build only, cmake/Fuzz.cmake).
if(TWINSERT_BUILD_FUZZ)
  twinsert_add_fuzzer(fuzz_ur_decoders fuzz/fuzz_ur_decoders.cpp)
  target_link_libraries(fuzz_ur_decoders PRIVATE twinsert::ur)
endif()
