// SPDX-License-Identifier: MIT
#pragma once
// SHA-256 (FIPS 180-4) of buffers and files: the provenance digest of the logs a model was trained on.
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

namespace gripforce::cli {

using Sha256 = std::array<std::uint8_t, 32>;

/// SHA-256 of a buffer.
[[nodiscard]] Sha256 sha256(const std::uint8_t* data, std::size_t size);
/// SHA-256 of a file's bytes; throws std::runtime_error("path: reason").
[[nodiscard]] Sha256 sha256File(const std::string& path);
[[nodiscard]] std::string toHex(const Sha256& digest);

}  // namespace gripforce::cli
