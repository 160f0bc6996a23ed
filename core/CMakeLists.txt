add_library(twinsert_core
  src/frames.cpp
  src/mesh.cpp
  src/robot_model.cpp
  src/ur_kinematics.cpp
  src/cell.cpp
  src/part_model.cpp
  src/polygon2d.cpp)
add_library(twinsert::core ALIAS twinsert_core)
target_include_directories(twinsert_core PUBLIC include)
target_link_libraries(twinsert_core
  PUBLIC Eigen3::Eigen
  PRIVATE twinsert_warnings twinsert_urdfdom assimp::assimp nlohmann_json::nlohmann_json)

if(TWINSERT_BUILD_TESTS)
  # The conformance suite every core::Cell backend runs (typed GoogleTest tests in a header):
  # the twin, the mock and, over its protocols, the physical cell.
  add_library(twinsert_core_testkit INTERFACE)
  add_library(twinsert::core_testkit ALIAS twinsert_core_testkit)
  target_include_directories(twinsert_core_testkit INTERFACE testkit/include)
  target_link_libraries(twinsert_core_testkit INTERFACE twinsert::core GTest::gtest)
  add_subdirectory(tests)
endif()
