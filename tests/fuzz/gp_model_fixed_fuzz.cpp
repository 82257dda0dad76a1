// SPDX-License-Identifier: MIT
// libFuzzer target: the model loader with the file size and the CRC-32C written into the input first, as the
// serialiser writes them, so mutations reach the field validation (ranges, sizes, L·Lᵀ = K, probes).
#include <cstddef>
#include <cstdint>
#include <vector>

#include "estimators/gp_model_format.hpp"
#include "gp_model_fuzz.hpp"

namespace {

// docs/model-format.md: the u32 file size at byte 12 of the 16-byte header, and in the last 4 bytes the
// CRC-32C of everything before them; both little-endian.
constexpr std::size_t kSizeFieldOffset = 12;
constexpr std::size_t kCrcBytes = 4;

void putU32(std::uint8_t* at, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) at[i] = static_cast<std::uint8_t>(v >> (8 * i));
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < kSizeFieldOffset + 4 + kCrcBytes) return 0;  // no room for the fields the fix-up writes
  std::vector<std::uint8_t> bytes(data, data + size);
  putU32(bytes.data() + kSizeFieldOffset, static_cast<std::uint32_t>(size));
  putU32(bytes.data() + size - kCrcBytes, gripforce::est::crc32c(bytes.data(), size - kCrcBytes));
  gripforce::fuzz::checkGpModelParse(bytes);
  return 0;
}
