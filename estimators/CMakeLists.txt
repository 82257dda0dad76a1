# SPDX-License-Identifier: MIT
# Pure estimation math on Eigen: no I/O, no system calls, no heap allocation in any per-sample call.
# gripforce_estimators is what runs: the estimators, the GP kernel, predictor and model codec. gripforced links it.
add_library(gripforce_estimators STATIC
  estimator.cpp
  velocity_filter.cpp
  dynamic_model.cpp
  dynamic_ukf.cpp
  gp_kernel.cpp
  gp_ukf.cpp
  gp_features.cpp
  gp_predictor.cpp
  gp_estimator.cpp
  gp_model_format.cpp
)
target_include_directories(gripforce_estimators PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(gripforce_estimators PUBLIC Eigen3::Eigen gripforce_options)

# gripforce_training is the offline GP training (NLopt, dynamic-size Eigen, subset selection, coupling fit),
# for the CLI and the tests only: gripforced must never link it (test gripforced_links_no_training). Its
# source stays beside the run-time GP files it builds on (gp_train.hpp includes gp_kernel.hpp and
# gp_model.hpp), so includes read "estimators/gp_train.hpp" as before; the boundary is this target.
add_library(gripforce_training STATIC gp_train.cpp)
target_link_libraries(gripforce_training PUBLIC gripforce_estimators PRIVATE NLopt::nlopt)
