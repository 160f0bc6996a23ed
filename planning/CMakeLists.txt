# planning/: collision world (Bullet collision only), grasp and placement analysis, and later the
# regrasp graph and motion planning. One library per sub-module, each owning its folder.
add_subdirectory(collision)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/grasps/CMakeLists.txt)
  add_subdirectory(grasps)
endif()
add_subdirectory(motion)
add_subdirectory(tamp)
