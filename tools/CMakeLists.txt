# SPDX-License-Identifier: MIT
# The offline side, as two libraries and the `gripforce` executable (one sub-command per cmd_*.cpp):
#   gripforce_sim  the gripper simulator and the writer of its recordings (tools/sim/)
#   gripforce_cli  recordings as cycles, GP datasets and the training pipeline (trainGpModel, on
#                  gripforce_training), evaluation (offline replay through the daemon's core), import of real
#                  recordings, model files and digests
# Helper scripts live beside them.
add_library(gripforce_sim STATIC
  sim/gripper_model.cpp
  sim/simulator.cpp
  sim/recording_writer.cpp
)
target_include_directories(gripforce_sim PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(gripforce_sim PUBLIC gripforce_drivers gripforce_options PRIVATE fmt::fmt)

add_library(gripforce_cli STATIC
  log_cycles.cpp
  gp_dataset.cpp
  dynamic_identification.cpp
  evaluation.cpp
  eval_report.cpp
  import/mrdlab.cpp
  model_writer.cpp
  sha256.cpp
  train_model.cpp
)
target_include_directories(gripforce_cli PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(gripforce_cli PUBLIC gripforce_daemon_core gripforce_training gripforce_drivers
                                           gripforce_estimators gripforce_version gripforce_options PRIVATE fmt::fmt)

add_executable(gripforce
  gripforce.cpp
  cmd_version.cpp
  cmd_sim.cpp
  cmd_import.cpp
  cmd_train.cpp
  cmd_predict.cpp
  cmd_inspect.cpp
  cmd_eval.cpp
  cmd_retime.cpp
  cmd_identify.cpp
  cmd_offset.cpp
)
target_link_libraries(gripforce PRIVATE gripforce_cli gripforce_sim gripforce_version CLI11::CLI11 fmt::fmt
                                        gripforce_options)
install(TARGETS gripforce RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
