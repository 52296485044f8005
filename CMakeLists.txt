cmake_minimum_required(VERSION 3.20)
project(otmfrac LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(OTM_BUILD_TESTS "Build the C++ unit tests (GoogleTest)" OFF)
option(OTM_BUILD_BENCH "Build the C++ step benchmark experiments/benchmarks/bench_step" OFF)
# -march=native: wider SIMD packets for the LME exponentials (about 2x on AVX-512). Off by default:
# the binary would not run on older CPUs, and results may differ from the default build in the last
# bits (docs/performance.md); no test relies on it.
option(OTM_NATIVE "Compile the kernel with -march=native" OFF)
# A build of the extension module with a pybind11 type registry of its own, so that it can be loaded
# beside another build of otmfrac._core in one process (experiments/benchmarks/interleaved_builds.py,
# which times two builds of the kernel in alternating chunks of one run); nothing else changes.
option(OTM_PYBIND11_ISOLATE "Give the extension module its own pybind11 registry (for a second build in one process)" OFF)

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

if(OTM_BUILD_BENCH)
  add_executable(bench_step experiments/benchmarks/bench_step.cpp)
  target_link_libraries(bench_step PRIVATE otmcore)
  target_compile_options(bench_step PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-O3 -Wall -Wextra>)
endif()

if(SKBUILD)
  add_subdirectory(bindings)
endif()
