// SPDX-License-Identifier: MIT
#pragma once
// Reads frozen GP model files from disk: the one reader, shared by gripforced and the CLI (format:
// docs/model-format.md; codec: estimators/gp_model_format.hpp, pure). Start-up, hot reload and offline tools
// only: it allocates and makes system calls, never on the real-time path.
#include <string>

#include "estimators/gp_model.hpp"

namespace gripforce::drv {

/// Reads at most est::kGpModelMaxBytes + 1 bytes of `path` (so a file too large is refused without reading it
/// all) and parses them with est::parseGpModel's full validation. On failure returns false, leaves `model`
/// unspecified and sets `error` to "path: reason" (cannot open, read error, too large, not a model, truncated
/// or corrupt).
[[nodiscard]] bool readModelFile(const std::string& path, est::GpModel& model, std::string& error);

}  // namespace gripforce::drv
