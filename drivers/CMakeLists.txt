# SPDX-License-Identifier: MIT
# The only code that touches sockets, netlink, files of frames, the reading of frozen model files, and the
# writing of output files whole or not at all (output_file).
add_library(gripforce_drivers STATIC
  can_error.cpp
  can_socket.cpp
  candump_log.cpp
  link_monitor.cpp
  protocol.cpp
  config_toml.cpp
  model_file.cpp
  output_file.cpp
)
target_include_directories(gripforce_drivers PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
# model_file reads est::GpModel (its header is in the public interface) with est::parseGpModel.
target_link_libraries(gripforce_drivers PUBLIC gripforce_estimators gripforce_options PRIVATE PkgConfig::SOCKETCAN tomlplusplus::tomlplusplus)
