# SPDX-License-Identifier: MIT
# gripforced, the real-time daemon, as two libraries and main():
#   gripforce_daemon_core  the cycle logic the offline replay (`gripforce eval`) shares with the daemon, and the
#                          configuration and estimator factory: no sockets, no threads, no logging
#   gripforce_daemon_rt    the real-time loop around it (epoll, timerfd, the CAN socket), the flight recorder,
#                          the statistics, the real-time set-up and the per-interface instance lock
#   gripforce_daemon_log   logging: the journal or console sink, the link supervisor's messages
add_library(gripforce_daemon_core STATIC
  cycle_assembler.cpp
  cycle_engine.cpp
  cycle_processor.cpp
  daemon_config.cpp
  estimator_factory.cpp
)
target_include_directories(gripforce_daemon_core PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(gripforce_daemon_core PUBLIC gripforce_drivers gripforce_estimators gripforce_options)

add_library(gripforce_daemon_rt STATIC
  flight_recorder.cpp
  instance_lock.cpp
  loop_stats.cpp
  realtime.cpp
  rt_loop.cpp
)
target_link_libraries(gripforce_daemon_rt PUBLIC gripforce_daemon_core Threads::Threads)

# The daemon's logging (off the real-time path): the journal or console sink, the link supervisor's messages.
add_library(gripforce_daemon_log STATIC logging.cpp)
target_link_libraries(gripforce_daemon_log PUBLIC gripforce_drivers spdlog::spdlog gripforce_options
                                           PRIVATE PkgConfig::SYSTEMD)

add_executable(gripforced main.cpp)
target_link_libraries(gripforced PRIVATE gripforce_daemon_rt gripforce_daemon_log gripforce_version CLI11::CLI11
                                         spdlog::spdlog PkgConfig::SYSTEMD)
install(TARGETS gripforced RUNTIME DESTINATION ${CMAKE_INSTALL_SBINDIR})
