// SPDX-License-Identifier: MIT
// drivers/model_file: the validated read of frozen GP models, shared by gripforced and the CLI.
#include "drivers/model_file.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "estimators/gp_model_format.hpp"
#include "estimators/gp_train.hpp"
#include "support/model_files.hpp"
#include "support/temp_dir.hpp"

namespace drv = gripforce::drv;
namespace est = gripforce::est;
using gripforce::test::TempDir;

using gripforce::test::readError;
using gripforce::test::smallModel;
using gripforce::test::writeBytes;

TEST(ReadModelFile, goodFileRoundTrips) {
  const TempDir dir;
  const std::string path = dir.file("model.gpm");
  const est::GpModel m = smallModel();
  writeBytes(path, est::serialiseGpModel(m));
  est::GpModel r;
  std::string error;
  ASSERT_TRUE(drv::readModelFile(path, r, error)) << error;
  EXPECT_EQ(est::serialiseGpModel(r), est::serialiseGpModel(m));
}

TEST(ReadModelFile, missingFileIsRefusedWithItsName) {
  const TempDir dir;
  const std::string path = dir.file("missing.gpm");
  EXPECT_EQ(readError(path), path + ": No such file or directory");
  EXPECT_EQ(readError(dir.path()).rfind(dir.path() + ": read error: ", 0), 0u) << readError(dir.path());
}

TEST(ReadModelFile, oversizeFileIsRefusedWithItsName) {
  const TempDir dir;
  // One byte over the largest valid model, starting like a model: too large, read no further.
  std::vector<std::uint8_t> bytes(est::kGpModelMaxBytes + 1, 0);
  std::copy(est::kGpModelMagic, est::kGpModelMagic + est::kGpModelMagicSize, bytes.begin());
  const std::string large = dir.file("large.gpm");
  writeBytes(large, bytes);
  EXPECT_EQ(readError(large), large + ": larger than the largest valid GP model (" +
                                  std::to_string(est::kGpModelMaxBytes) + " bytes)");
  // As large, but not a model at all: say that instead.
  bytes[0] = 'X';
  const std::string other = dir.file("other.bin");
  writeBytes(other, bytes);
  EXPECT_EQ(readError(other), other + ": not a gripforce GP model (bad magic)");
}

TEST(ReadModelFile, truncatedOrCorruptFileIsRefusedWithItsName) {
  const TempDir dir;
  const std::vector<std::uint8_t> good = est::serialiseGpModel(smallModel());
  for (const std::size_t size : {std::size_t{0}, std::size_t{10}, good.size() / 2, good.size() - 1}) {
    const std::string path = dir.file("trunc" + std::to_string(size) + ".gpm");
    writeBytes(path,
               std::vector<std::uint8_t>(good.begin(), good.begin() + static_cast<std::ptrdiff_t>(size)));
    const std::string error = readError(path);
    EXPECT_EQ(error.rfind(path + ": ", 0), 0u) << size << ": " << error;
    EXPECT_GT(error.size(), path.size() + 2) << "a reason follows the name";
  }
  std::vector<std::uint8_t> flipped = good;
  flipped[flipped.size() / 2] ^= 0x10;
  const std::string path = dir.file("flipped.gpm");
  writeBytes(path, flipped);
  EXPECT_EQ(readError(path).rfind(path + ": ", 0), 0u) << readError(path);
}
