cmake_minimum_required(VERSION 3.22)
project(twinsert VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(TWINSERT_WERROR "Treat warnings in twinsert code as errors" OFF)
option(TWINSERT_BUILD_TESTS "Build the GoogleTest suites" ON)
option(TWINSERT_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(TWINSERT_BUILD_FUZZ "Fuzz build: only the libFuzzer targets and the libraries they test (clang)" OFF)
option(TWINSERT_FUZZ_TESTS "ctest runs the libFuzzer targets briefly (a clang fuzz build in <build>/fuzz)" ON)
if(TWINSERT_BUILD_FUZZ)
  set(TWINSERT_BUILD_TESTS OFF)
  set(TWINSERT_BUILD_BENCH OFF)
endif()

# Warnings apply to our targets only; third-party headers come in as SYSTEM includes.
add_library(twinsert_warnings INTERFACE)
target_compile_options(twinsert_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
                                                   -Wnon-virtual-dtor -Wconversion -Wno-sign-conversion)
if(TWINSERT_WERROR)
  target_compile_options(twinsert_warnings INTERFACE -Werror)
endif()

include(cmake/Dependencies.cmake)

# Absolute path of assets/, compiled into tests and tools so they run from any directory.
set(TWINSERT_ASSETS_DIR "${CMAKE_CURRENT_SOURCE_DIR}/assets")

# The fuzz build (`make fuzz`, and <build>/fuzz for ctest) compiles only what the fuzz targets
# link, all instrumented, so clang never has to build the rest (cmake/Fuzz.cmake).
if(TWINSERT_BUILD_FUZZ)
  include(cmake/Fuzz.cmake)
  return()
endif()

if(TWINSERT_BUILD_TESTS)
  enable_testing()
  include(GoogleTest)
  if(TWINSERT_FUZZ_TESTS)
    include(cmake/FuzzTests.cmake)
  endif()
endif()

add_subdirectory(core)
add_subdirectory(ur)
add_subdirectory(planning)
add_subdirectory(twin)
add_subdirectory(protocol)
add_subdirectory(compliance)
add_subdirectory(server)
add_subdirectory(viewer)
add_subdirectory(ursim)
add_subdirectory(tests)
add_subdirectory(tools)
if(TWINSERT_BUILD_BENCH)
  add_subdirectory(bench)
endif()
