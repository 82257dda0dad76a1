// SPDX-License-Identifier: MIT
#pragma once
// What both model-loader fuzz targets check (gp_model_fuzz.cpp: raw bytes; gp_model_fixed_fuzz.cpp: size and
// checksum fixed up first): parseGpModel never misbehaves, a refusal says why, and a model it accepts
// serialises back to the same bytes.
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "estimators/gp_model.hpp"
#include "estimators/gp_model_format.hpp"

namespace gripforce::fuzz {

inline void checkGpModelParse(const std::vector<std::uint8_t>& bytes) {
  est::GpModel model;
  std::string error;
  if (!est::parseGpModel(bytes.data(), bytes.size(), model, error)) {
    if (error.empty()) std::abort();
    return;
  }
  if (est::serialiseGpModel(model) != bytes) std::abort();
}

}  // namespace gripforce::fuzz
