# SPDX-License-Identifier: MIT
# gripforced, the real-time daemon. Its pure parts (cycle assembly and processing) are also compiled into the
# offline tool and the tests through GRIPFORCE_DAEMON_CORE_SOURCES, so offline replay runs the same code.
set(GRIPFORCE_DAEMON_CORE_SOURCES
  ${CMAKE_CURRENT_SOURCE_DIR}/cycle_assembler.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/cycle_processor.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/daemon_config.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/estimator_factory.cpp
  PARENT_SCOPE)
set(GRIPFORCE_DAEMON_SOURCES
  ${CMAKE_CURRENT_SOURCE_DIR}/cycle_assembler.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/cycle_processor.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/daemon_config.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/estimator_factory.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/flight_recorder.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/loop_stats.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/realtime.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/rt_loop.cpp
  PARENT_SCOPE)
add_executable(gripforced
  main.cpp
  cycle_assembler.cpp
  cycle_processor.cpp
  daemon_config.cpp
  estimator_factory.cpp
  flight_recorder.cpp
  loop_stats.cpp
  realtime.cpp
  rt_loop.cpp
)
target_include_directories(gripforced PRIVATE ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}/generated)
target_link_libraries(gripforced PRIVATE gripforce_estimators gripforce_drivers CLI11::CLI11 spdlog::spdlog
                                         PkgConfig::SYSTEMD Threads::Threads gripforce_options)
install(TARGETS gripforced RUNTIME DESTINATION sbin)
