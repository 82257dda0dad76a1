# SPDX-License-Identifier: MIT
# Pure estimation math on Eigen: no I/O, no system calls, no heap allocation in any per-sample call.
add_library(gripforce_estimators STATIC
  velocity_filter.cpp
)
target_include_directories(gripforce_estimators PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(gripforce_estimators PUBLIC Eigen3::Eigen gripforce_options)
