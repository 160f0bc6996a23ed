# Bullet digital twin of the cell behind the Cell interface (core/cell_interface.hpp).
add_library(twinsert_twin
  src/twin_cell.cpp
  src/bullet_shapes.cpp
  src/convex_pair_algorithm.cpp
  src/feature_contact.cpp
  src/ft_sensor_model.cpp
  src/servo_model.cpp
  src/builtin_parts.cpp
  src/insertion_scene.cpp)
add_library(twinsert::twin ALIAS twinsert_twin)
target_include_directories(twinsert_twin PUBLIC include)
target_link_libraries(twinsert_twin
  PUBLIC twinsert::core
  PRIVATE twinsert_bullet_dynamics twinsert_warnings)

if(TWINSERT_BUILD_TESTS)
  add_subdirectory(tests)
endif()
