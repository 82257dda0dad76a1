# SPDX-License-Identifier: MIT
# The offline CLI `gripforce` (one sub-command per cmd_*.cpp). Helper scripts live beside it.
add_executable(gripforce
  gripforce.cpp
  cmd_version.cpp
  cmd_sim.cpp
  sim/gripper_model.cpp
  sim/simulator.cpp
  sim/recording_writer.cpp
  cmd_import.cpp
  import/mrdlab.cpp
  cmd_train.cpp
  cmd_predict.cpp
  cmd_inspect.cpp
  log_cycles.cpp
  gp_dataset.cpp
  model_writer.cpp
  sha256.cpp
  cmd_eval.cpp
  cmd_retime.cpp
  evaluation.cpp
  ${GRIPFORCE_DAEMON_CORE_SOURCES}
)
target_include_directories(gripforce PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(gripforce PRIVATE gripforce_version gripforce_estimators gripforce_drivers CLI11::CLI11 fmt::fmt gripforce_options)
