// SPDX-License-Identifier: MIT
#pragma once
// Shared by the tests of the model-file reader (drivers/model_file) and writer (tools/model_writer): a tiny
// trained model, raw bytes to a file, and the reader's verdict on a file.
#include <gtest/gtest.h>

#include <cstdint>
#include <fstream>
#include <string>
#include <vector>

#include "drivers/model_file.hpp"
#include "estimators/gp_model.hpp"
#include "estimators/gp_train.hpp"

namespace gripforce::test {

/// Both jaws trained on three points with the seed's hyperparameters.
inline est::GpModel smallModel() {
  est::GpModel m;
  est::GpTrainConfig c;
  c.optimize = false;
  c.initial = est::paperHyper(2);
  for (auto& j : m.jaws) j = est::trainJaw({0.0, 0.0, 0.5, 0.01, 1.0, 0.03}, {0.0, 1.0, 3.0}, 2, c);
  m.provenance.instrument = "test";
  return m;
}

inline void writeBytes(const std::string& path, const std::vector<std::uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  ASSERT_TRUE(out.good()) << path;
}

/// drv::readModelFile's error for `path`, or "" if it read a model.
inline std::string readError(const std::string& path) {
  est::GpModel model;
  std::string error;
  return drv::readModelFile(path, model, error) ? std::string() : error;
}

}  // namespace gripforce::test
