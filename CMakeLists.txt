# SPDX-License-Identifier: MIT
cmake_minimum_required(VERSION 3.25)
project(gripforce VERSION 0.1.0 DESCRIPTION "Sensorless grip force estimation" LANGUAGES CXX)

option(GRIPFORCE_WERROR "Treat compiler warnings as errors (CI)" OFF)
option(GRIPFORCE_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(GRIPFORCE_TSAN "Build with ThreadSanitizer (docs/testing.md)" OFF)
option(GRIPFORCE_BUILD_TESTS "Build the test suite" ON)

# Every dependency is a Debian 12 package installed by tools/install-deps (docs/dependencies.md).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(NLopt REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SOCKETCAN REQUIRED IMPORTED_TARGET libsocketcan)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)

# Project-wide compile settings live on this interface target, never in global flags.
add_library(gripforce_options INTERFACE)
target_compile_features(gripforce_options INTERFACE cxx_std_20)
target_compile_options(gripforce_options INTERFACE -Wall -Wextra -Wpedantic $<$<BOOL:${GRIPFORCE_WERROR}>:-Werror>)
if(GRIPFORCE_SANITIZE)
  target_compile_options(gripforce_options INTERFACE -fsanitize=address,undefined -fno-sanitize-recover=undefined
                                                     -fno-omit-frame-pointer)
  target_link_options(gripforce_options INTERFACE -fsanitize=address,undefined)
endif()
if(GRIPFORCE_TSAN)
  if(GRIPFORCE_SANITIZE)
    message(FATAL_ERROR "GRIPFORCE_TSAN and GRIPFORCE_SANITIZE exclude each other (one sanitizer runtime per build)")
  endif()
  target_compile_options(gripforce_options INTERFACE -fsanitize=thread -fno-omit-frame-pointer)
  target_link_options(gripforce_options INTERFACE -fsanitize=thread)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

# tools/version.hpp, shared by gripforce and gripforced.
configure_file(tools/version.hpp.in ${CMAKE_BINARY_DIR}/generated/tools/version.hpp @ONLY)

add_subdirectory(estimators)
add_subdirectory(drivers)
add_subdirectory(daemon)
add_subdirectory(tools)

if(GRIPFORCE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
