# SPDX-License-Identifier: MIT
# gripforced, the real-time daemon. Its parts other than main() are also compiled into the offline tool
# (GRIPFORCE_DAEMON_CORE_SOURCES: offline replay runs the same cycle code) and the tests (GRIPFORCE_DAEMON_SOURCES).
set(core_sources
  ${CMAKE_CURRENT_SOURCE_DIR}/cycle_assembler.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/cycle_processor.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/daemon_config.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/estimator_factory.cpp)
set(daemon_sources ${core_sources}
  ${CMAKE_CURRENT_SOURCE_DIR}/flight_recorder.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/loop_stats.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/realtime.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/rt_loop.cpp)
set(GRIPFORCE_DAEMON_CORE_SOURCES ${core_sources} PARENT_SCOPE)
set(GRIPFORCE_DAEMON_SOURCES ${daemon_sources} PARENT_SCOPE)

add_executable(gripforced main.cpp ${daemon_sources})
target_include_directories(gripforced PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(gripforced PRIVATE gripforce_version gripforce_estimators gripforce_drivers CLI11::CLI11 spdlog::spdlog
                                         PkgConfig::SYSTEMD Threads::Threads gripforce_options)
install(TARGETS gripforced RUNTIME DESTINATION sbin)
