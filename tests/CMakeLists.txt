# Cross-module tests. Module unit tests live beside their code (core/tests, planning/*/tests).
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/parts/CMakeLists.txt)
  add_subdirectory(parts)
endif()

# Generated assets are checked in; regenerating them must give the same bytes.
find_package(Python3 COMPONENTS Interpreter REQUIRED)
add_test(NAME generated_urdf_is_reproducible
  COMMAND ${CMAKE_COMMAND}
    -DPYTHON=${Python3_EXECUTABLE}
    -DGENERATOR=${TWINSERT_ASSETS_DIR}/robots/generate_ur3_2f85.py
    -DCHECKED_IN=${TWINSERT_ASSETS_DIR}/robots/ur3_2f85.urdf
    -DOUT=${CMAKE_CURRENT_BINARY_DIR}/ur3_2f85.regenerated.urdf
    -P ${CMAKE_CURRENT_SOURCE_DIR}/compare_generated.cmake)

# The physical backend against its emulator (built when the emulator is).
if(TARGET twinsert_ursim AND TWINSERT_BUILD_TESTS)
  add_subdirectory(ur_backend)
endif()
