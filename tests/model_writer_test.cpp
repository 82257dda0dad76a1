// SPDX-License-Identifier: MIT
#include "tools/model_writer.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "drivers/model_file.hpp"
#include "estimators/gp_model_format.hpp"
#include "estimators/gp_train.hpp"
#include "support/model_files.hpp"
#include "support/temp_dir.hpp"

namespace cli = gripforce::cli;
namespace drv = gripforce::drv;
namespace est = gripforce::est;
using gripforce::test::TempDir;

using gripforce::test::readError;
using gripforce::test::smallModel;
using gripforce::test::writeBytes;

TEST(ModelWriter, writeThenReadRoundTrips) {
  const TempDir dir;
  const std::string path = dir.file("model.gpm");
  const est::GpModel m = smallModel();
  cli::writeModelFile(path, m);
  const est::GpModel r = cli::readModelOrThrow(path);
  EXPECT_EQ(est::serialiseGpModel(r), est::serialiseGpModel(m));
}

TEST(ModelWriter, readThrowsTheReadersErrorAndWriteNamesItsFile) {
  const TempDir dir;
  const std::string path = dir.file("trunc.gpm");
  auto bytes = est::serialiseGpModel(smallModel());
  bytes.resize(bytes.size() / 2);
  writeBytes(path, bytes);
  try {
    (void)cli::readModelOrThrow(path);
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(e.what(), readError(path));
  }
  EXPECT_THROW((void)cli::readModelOrThrow(dir.file("missing.gpm")), std::runtime_error);
  try {
    cli::writeModelFile("/nonexistent/dir/m.gpm", smallModel());
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()).rfind(
                  "/nonexistent/dir/m.gpm: cannot create a temporary file in /nonexistent/dir", 0),
              0u)
        << e.what();
  }
}
