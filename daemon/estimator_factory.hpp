// SPDX-License-Identifier: MIT
#pragma once
// Builds the configured estimator, loading and validating its frozen model. Start-up and hot reload only
// (allocates, reads files); the loop only ever calls the result's step()/skip().
#include <memory>
#include <string>

#include "daemon/daemon_config.hpp"
#include "estimators/estimator.hpp"

namespace gripforce::daemon {

/// Reads and validates `model_path` for the configured estimator. On failure returns nullptr and a message
/// naming the file and the problem.
[[nodiscard]] std::unique_ptr<est::Estimator> buildEstimator(const DaemonConfig& config,
                                                             const std::string& model_path,
                                                             std::string& error);

}  // namespace gripforce::daemon
