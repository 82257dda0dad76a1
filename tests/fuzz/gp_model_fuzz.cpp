// SPDX-License-Identifier: MIT
// libFuzzer target: the model loader (estimators/gp_model_format.hpp parseGpModel) on raw bytes. Nearly every
// mutation stops at the size field or the checksum; gp_model_fixed_fuzz.cpp gets past them.
#include <cstddef>
#include <cstdint>
#include <vector>

#include "gp_model_fuzz.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  gripforce::fuzz::checkGpModelParse(std::vector<std::uint8_t>(data, data + size));
  return 0;
}
