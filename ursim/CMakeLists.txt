# ursim/: twinsert-ursim, the cell's two UR3 controllers (Robotiq 2F-85 and FT300 sockets
# included) emulated over the real protocols and backed by one Bullet twin (docs/ursim.md). The
# physical backend (ur/) is tested against it.
if(NOT TARGET twinsert::twin)
  return()  # the emulator is backed by the twin
endif()
find_package(Threads REQUIRED)

add_library(twinsert_ursim src/emulator.cpp src/sessions.cpp src/control.cpp)
add_library(twinsert::ursim ALIAS twinsert_ursim)
target_include_directories(twinsert_ursim PUBLIC include)
target_link_libraries(twinsert_ursim PUBLIC twinsert::ur twinsert::server twinsert::core twinsert::protocol
                                            Threads::Threads PRIVATE twinsert_warnings)

add_executable(twinsert-ursim main.cpp)
target_link_libraries(twinsert-ursim PRIVATE twinsert::ursim twinsert_warnings)
target_compile_definitions(twinsert-ursim PRIVATE TWINSERT_ASSETS_DIR="${TWINSERT_ASSETS_DIR}")

if(TWINSERT_BUILD_TESTS)
  add_executable(ursim_tests tests/test_ursim.cpp)
  target_link_libraries(ursim_tests PRIVATE twinsert::ursim twinsert_warnings GTest::gtest_main)
  target_compile_definitions(ursim_tests PRIVATE TWINSERT_ASSETS_DIR="${TWINSERT_ASSETS_DIR}")
  gtest_discover_tests(ursim_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 60)
endif()
