add_executable(twin_tests
  test_ft_sensor_model.cpp
  test_servo_model.cpp
  test_cell_interface_twin.cpp
  test_twin_physics.cpp
  test_twin_assemblies.cpp
  test_feature_contact.cpp)
target_link_libraries(twin_tests PRIVATE twinsert::twin twinsert::core twinsert::core_testkit twinsert_warnings
                                         GTest::gtest_main)
# The feature contact model's geometry is private to the twin; its tests read its header.
target_include_directories(twin_tests PRIVATE ${PROJECT_SOURCE_DIR}/twin/src)
target_link_libraries(twin_tests PRIVATE twinsert_bullet_dynamics)
target_compile_definitions(twin_tests PRIVATE TWINSERT_ASSETS_DIR="${TWINSERT_ASSETS_DIR}")
gtest_discover_tests(twin_tests DISCOVERY_TIMEOUT 60)
