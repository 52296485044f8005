cmake_minimum_required(VERSION 3.20)
project(otmfrac LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(OTM_BUILD_TESTS "Build the C++ unit tests (GoogleTest)" OFF)

# Eigen: a system Eigen if CMake finds one, else the PyPI package cmeel-eigen,
# whose prefix `python -m cmeel cmake` prints (CMake does not search it by itself).
find_package(Eigen3 3.4 QUIET NO_MODULE)
if(NOT Eigen3_FOUND)
  find_package(Python COMPONENTS Interpreter REQUIRED)
  execute_process(COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
                  OUTPUT_VARIABLE _cmeel_prefix OUTPUT_STRIP_TRAILING_WHITESPACE
                  RESULT_VARIABLE _cmeel_rc)
  if(_cmeel_rc EQUAL 0)
    list(APPEND CMAKE_PREFIX_PATH "${_cmeel_prefix}")
  endif()
  find_package(Eigen3 3.4 REQUIRED NO_MODULE)
endif()

if(OTM_BUILD_TESTS)
  enable_testing()
endif()
add_subdirectory(core)

if(SKBUILD)
  add_subdirectory(bindings)
endif()
