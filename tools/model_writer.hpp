// SPDX-License-Identifier: MIT
#pragma once
// Frozen GP model files for the CLI (format: docs/model-format.md, codec: estimators/gp_model_format.hpp):
// the atomic write, and a throwing front end of the one reader, drv::readModelFile (drivers/model_file.hpp).
#include <string>

#include "drivers/output_file.hpp"
#include "estimators/gp_model.hpp"

namespace gripforce::cli {

/// Writes atomically (drv::OutputFile: a unique temporary beside `path`, fsync, rename), so a failed write
/// never leaves a half-written model or touches the old one; throws std::runtime_error("path: reason").
void writeModelFile(const std::string& path, const est::GpModel& model);
/// The same into an output opened beforehand (so that a target that cannot be created fails before a long
/// computation, not after); commits it.
void writeModelFile(drv::OutputFile& out, const est::GpModel& model);

/// drv::readModelFile for the CLI: throws std::runtime_error("path: reason") instead of returning false.
[[nodiscard]] est::GpModel readModelOrThrow(const std::string& path);

}  // namespace gripforce::cli
