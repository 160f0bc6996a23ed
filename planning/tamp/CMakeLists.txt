# Task and motion planning for the assembly job: regrasp graphs with handover and placements,
# motions (planning/motion), the plan's typed steps and their execution on the Cell interface.
add_library(twinsert_planning_tamp
  src/plan.cpp src/assembly_planner.cpp src/job_planner.cpp src/regrasp_graph.cpp src/grasp_sequence_search.cpp
  src/edge_realizer.cpp src/grasp_selection.cpp src/part_problems.cpp src/plan_executor.cpp)
add_library(twinsert::planning_tamp ALIAS twinsert_planning_tamp)
target_include_directories(twinsert_planning_tamp PUBLIC include)
target_link_libraries(twinsert_planning_tamp
  PUBLIC twinsert::core twinsert::planning_collision twinsert::planning_grasps twinsert::planning_motion
         nlohmann_json::nlohmann_json
  PRIVATE twinsert_warnings)

if(TWINSERT_BUILD_TESTS)
  add_subdirectory(tests)
endif()
