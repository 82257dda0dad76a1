// SPDX-License-Identifier: MIT
#include "tools/model_writer.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <vector>

#include "drivers/model_file.hpp"
#include "estimators/gp_model_format.hpp"

namespace gripforce::cli {
namespace {

[[noreturn]] void ioError(const std::string& path, const std::string& what) {
  throw std::runtime_error(path + ": " + what);
}

}  // namespace

void writeModelFile(const std::string& path, const est::GpModel& model) {
  const std::vector<std::uint8_t> bytes = est::serialiseGpModel(model);
  const std::string tmp = path + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) ioError(tmp, std::strerror(errno));
  const bool wrote = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  const bool flushed = std::fflush(f) == 0;
  const bool closed = std::fclose(f) == 0;
  if (!wrote || !flushed || !closed) {
    std::remove(tmp.c_str());
    ioError(tmp, "write failed");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    std::remove(tmp.c_str());
    ioError(path, why);
  }
}

est::GpModel readModelOrThrow(const std::string& path) {
  est::GpModel model;
  std::string error;
  if (!drv::readModelFile(path, model, error)) throw std::runtime_error(error);
  return model;
}

}  // namespace gripforce::cli
