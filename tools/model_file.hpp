// SPDX-License-Identifier: MIT
#pragma once
// Frozen GP model files on disk for the CLI (format: docs/model-format.md, codec:
// estimators/gp_model_format.hpp): the atomic write, a throwing front end of the reader in
// drivers/model_file.hpp, and the SHA-256 of a training log for the model's provenance.
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

#include "estimators/gp_model.hpp"

namespace gripforce::cli {

using Sha256 = std::array<std::uint8_t, 32>;

/// SHA-256 (FIPS 180-4) of a buffer.
[[nodiscard]] Sha256 sha256(const std::uint8_t* data, std::size_t size);
/// SHA-256 of a file's bytes; throws std::runtime_error("path: reason").
[[nodiscard]] Sha256 sha256File(const std::string& path);
[[nodiscard]] std::string toHex(const Sha256& digest);

/// Writes atomically (a temporary file beside `path`, then rename), so a failed write never leaves a
/// half-written model; throws std::runtime_error("path: reason").
void writeModelFile(const std::string& path, const est::GpModel& model);

/// drv::readModelFile (the one reader, shared with gripforced) for the CLI: throws
/// std::runtime_error("path: reason") instead of returning false.
[[nodiscard]] est::GpModel readModelFile(const std::string& path);

}  // namespace gripforce::cli
