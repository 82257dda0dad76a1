# SPDX-License-Identifier: MIT
# Pure estimation math on Eigen: no I/O, no system calls, no heap allocation in any per-sample call.
add_library(gripforce_estimators STATIC
  estimator.cpp
  velocity_filter.cpp
  dynamic_model.cpp
  dynamic_ukf.cpp
  gp_ukf.cpp
  gp_features.cpp
  gp_predictor.cpp
  gp_train.cpp
  gp_estimator.cpp
  gp_model_format.cpp
)
target_include_directories(gripforce_estimators PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(gripforce_estimators PUBLIC Eigen3::Eigen gripforce_options)
# GP training (offline) optimises hyperparameters with NLopt.
target_link_libraries(gripforce_estimators PRIVATE NLopt::nlopt)
