# SPDX-License-Identifier: MIT
# The offline CLI `gripforce` (one sub-command per cmd_*.cpp). Helper scripts live beside it.
configure_file(version.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/tools/version.hpp @ONLY)
add_executable(gripforce
  gripforce.cpp
  cmd_version.cpp
)
target_include_directories(gripforce PRIVATE ${CMAKE_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(gripforce PRIVATE gripforce_estimators gripforce_drivers CLI11::CLI11 fmt::fmt gripforce_options)
