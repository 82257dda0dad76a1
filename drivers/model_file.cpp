// SPDX-License-Identifier: MIT
#include "drivers/model_file.hpp"

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <vector>

#include "estimators/gp_model_format.hpp"

namespace gripforce::drv {
namespace {

struct FileCloser {
  void operator()(std::FILE* f) const {
    if (f != nullptr) std::fclose(f);
  }
};

// Grown in chunks, so reading a small model never allocates the 8.5 MB maximum.
constexpr std::size_t kChunkBytes = std::size_t{1} << 16;
// One byte past the largest valid model tells "too large" apart from "exactly the largest".
constexpr std::size_t kReadLimitBytes = est::kGpModelMaxBytes + 1;

bool fail(const std::string& path, const std::string& why, std::string& error) {
  error = path + ": " + why;
  return false;
}

}  // namespace

bool readModelFile(const std::string& path, est::GpModel& model, std::string& error) {
  std::unique_ptr<std::FILE, FileCloser> f(std::fopen(path.c_str(), "rb"));
  if (!f) return fail(path, std::strerror(errno), error);
  std::vector<std::uint8_t> bytes;
  while (bytes.size() < kReadLimitBytes) {
    const std::size_t have = bytes.size();
    bytes.resize(std::min(kReadLimitBytes, have + kChunkBytes));
    const std::size_t got = std::fread(bytes.data() + have, 1, bytes.size() - have, f.get());
    bytes.resize(have + got);
    if (got == 0) break;
  }
  if (std::ferror(f.get())) return fail(path, std::string("read error: ") + std::strerror(errno), error);
  if (bytes.size() > est::kGpModelMaxBytes) {
    const bool magic = std::memcmp(bytes.data(), est::kGpModelMagic, est::kGpModelMagicSize) == 0;
    return fail(
        path,
        magic ? "larger than the largest valid GP model (" + std::to_string(est::kGpModelMaxBytes) + " bytes)"
              : std::string("not a gripforce GP model (bad magic)"),
        error);
  }
  std::string why;
  if (!est::parseGpModel(bytes.data(), bytes.size(), model, why)) return fail(path, why, error);
  return true;
}

}  // namespace gripforce::drv
