// SPDX-License-Identifier: MIT
#include "tools/model_writer.hpp"

#include <stdexcept>
#include <string_view>
#include <vector>

#include "drivers/model_file.hpp"
#include "drivers/output_file.hpp"
#include "estimators/gp_model_format.hpp"

namespace gripforce::cli {
void writeModelFile(const std::string& path, const est::GpModel& model) {
  drv::OutputFile out;
  if (!out.open(path)) throw std::runtime_error(out.error());
  writeModelFile(out, model);
}

void writeModelFile(drv::OutputFile& out, const est::GpModel& model) {
  const std::vector<std::uint8_t> bytes = est::serialiseGpModel(model);
  if (!out.write(std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size())) ||
      !out.commit()) {
    throw std::runtime_error(out.error());
  }
}

est::GpModel readModelOrThrow(const std::string& path) {
  est::GpModel model;
  std::string error;
  if (!drv::readModelFile(path, model, error)) throw std::runtime_error(error);
  return model;
}

}  // namespace gripforce::cli
