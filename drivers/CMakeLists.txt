# SPDX-License-Identifier: MIT
# The only code that touches sockets, netlink or files of frames.
add_library(gripforce_drivers STATIC
  can_error.cpp
  can_socket.cpp
  candump_log.cpp
  link_monitor.cpp
  protocol.cpp
  config_toml.cpp
)
target_include_directories(gripforce_drivers PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(gripforce_drivers PUBLIC gripforce_options PRIVATE PkgConfig::SOCKETCAN tomlplusplus::tomlplusplus)
