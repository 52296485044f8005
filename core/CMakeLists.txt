add_library(otmcore STATIC
  src/lme.cpp
  src/neighbours.cpp
  src/material.cpp
  src/rigid.cpp
  src/erosion.cpp
  src/fragments.cpp
  src/stability.cpp
  src/solver.cpp
  src/parallel.cpp
)
target_include_directories(otmcore PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(otmcore PUBLIC Eigen3::Eigen)
# Hidden: the kernel is linked into the extension module whole, and a default-visibility symbol in PIC
# code may be interposed, so GCC called even small members through the PLT instead of inlining them
# (Simulation::gradient_norm: 4.6 % of a cracked step's samples, docs/performance.md).
set_target_properties(otmcore PROPERTIES POSITION_INDEPENDENT_CODE ON CXX_VISIBILITY_PRESET hidden
                      VISIBILITY_INLINES_HIDDEN ON)
# -fno-math-errno: no errno side effect for the math calls, so loops around them can vectorise;
# -fopenmp-simd: honour `#pragma omp simd` (the LME moment loop) even without OpenMP threads.
target_compile_options(otmcore PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-O3 -fno-math-errno -fopenmp-simd -Wall -Wextra>)
if(OTM_NATIVE)
  target_compile_options(otmcore PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-march=native>)
endif()
find_package(OpenMP)
if(OpenMP_CXX_FOUND)
  target_link_libraries(otmcore PUBLIC OpenMP::OpenMP_CXX)
  target_compile_definitions(otmcore PUBLIC OTM_HAVE_OPENMP=1)
endif()

if(OTM_BUILD_TESTS)
  find_package(GTest REQUIRED)
  file(GLOB OTM_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/*.cpp)
  add_executable(otmcore_tests ${OTM_TEST_SOURCES})
  target_link_libraries(otmcore_tests PRIVATE otmcore GTest::gtest_main)
  include(GoogleTest)
  gtest_discover_tests(otmcore_tests)
endif()
