cmake_minimum_required(VERSION 3.25)
project(omnicap VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

# Off for a user's build: a newer compiler's new warning must not break it. scripts/build,
# scripts/test-tsan and so CI turn it on.
option(OMNICAP_WERROR "Treat compiler warnings as errors" OFF)
option(OMNICAP_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(OMNICAP_BUILD_TESTS "Build the test suite" ON)
option(OMNICAP_BUILD_BENCH "Build the benchmarks" ON)
option(OMNICAP_FUZZ "Build the libFuzzer targets (clang)" OFF)

include(cmake/OmnicapTargets.cmake)

# Third-party libraries, all from Debian packages (scripts/install-deps).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(tl-expected REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core calib3d imgproc imgcodecs video aruco)

# Layers, bottom to top: each may use only the ones listed before it (see DESIGN.md).
add_subdirectory(core)
add_subdirectory(config)
add_subdirectory(drivers)
add_subdirectory(pipeline)
add_subdirectory(calib)
add_subdirectory(record)
add_subdirectory(render)
add_subdirectory(farm)
add_subdirectory(preview)
add_subdirectory(daemon)
add_subdirectory(tools)

if(OMNICAP_BUILD_TESTS OR OMNICAP_BUILD_BENCH)
  add_subdirectory(tests/support)
endif()
if(OMNICAP_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(OMNICAP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
