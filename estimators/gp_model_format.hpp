// SPDX-License-Identifier: MIT
#pragma once
// The frozen GP model file (docs/model-format.md): serialise to and parse from a byte buffer, no I/O.
// Version 2, little-endian, trailing CRC-32C. Parsing validates everything — sizes against the compile-time
// maxima before anything is allocated, finite numbers, the checksum, L·Lᵀ = K and K·α = y, and the probes
// recomputed with the run-time predictor — and refuses with a message naming the first problem.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "estimators/gp_model.hpp"

namespace gripforce::est {

inline constexpr std::uint16_t kGpModelFormatVersion = 2;
inline constexpr std::size_t kGpModelMagicSize = 8;
inline constexpr char kGpModelMagic[kGpModelMagicSize + 1] = "GFGPMDL1";
inline constexpr std::size_t kGpMaxToolVersionChars = 64;
inline constexpr std::size_t kGpMaxInstrumentChars = 256;
inline constexpr std::size_t kGpMaxSourceNameChars = 1024;

/// Largest well-formed file: both jaws at kGpMaxPoints × kGpMaxDims with the maximum probes and strings.
inline constexpr std::size_t kGpModelMaxBytes =
    16 + 56 + 32 + 8 + 6 + kGpMaxToolVersionChars + kGpMaxInstrumentChars + kGpMaxSourceNameChars +
    kJaws * (8 + 8 * (5 * kGpMaxDims + 10) + 8 * (kGpMaxPoints * kGpMaxDims + 2 * kGpMaxPoints) +
             8 * (kGpMaxPoints * (kGpMaxPoints + 1) / 2) + kGpMaxProbes * 8 * (kGpMaxDims + 2)) +
    4;
static_assert(kGpModelMaxBytes < (std::size_t{1} << 32), "the file size field is 32-bit");

/// CRC-32C (Castagnoli, reflected polynomial 0x82F63B78, initial and final XOR 0xFFFFFFFF).
[[nodiscard]] std::uint32_t crc32c(const std::uint8_t* data, std::size_t size);

/// Serialises a model. Throws std::invalid_argument if it cannot be represented (sizes over the maxima,
/// strings too long).
[[nodiscard]] std::vector<std::uint8_t> serialiseGpModel(const GpModel& model);

/// Parses and fully validates a buffer. On failure returns false with a message and leaves `out` unspecified.
/// Never reads outside [data, data + size) and never allocates more than a small multiple of size.
[[nodiscard]] bool parseGpModel(const std::uint8_t* data, std::size_t size, GpModel& out, std::string& error);

}  // namespace gripforce::est
