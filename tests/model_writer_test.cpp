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
#include "support/temp_dir.hpp"

namespace cli = gripforce::cli;
namespace drv = gripforce::drv;
namespace est = gripforce::est;
using gripforce::test::TempDir;

namespace {

est::GpModel smallModel() {
  est::GpModel m;
  est::GpTrainConfig c;
  c.optimize = false;
  c.initial = est::paperHyper(2);
  for (auto& j : m.jaws) j = est::trainJaw({0.0, 0.0, 0.5, 0.01, 1.0, 0.03}, {0.0, 1.0, 3.0}, 2, c);
  m.provenance.instrument = "test";
  return m;
}

void writeBytes(const std::string& path, const std::vector<std::uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  ASSERT_TRUE(out.good()) << path;
}

/// drv::readModelFile's error for `path`, or "" if it read a model.
std::string readError(const std::string& path) {
  est::GpModel model;
  std::string error;
  return drv::readModelFile(path, model, error) ? std::string() : error;
}

}  // namespace

TEST(ModelWriter, writeThenReadRoundTrips) {
  const TempDir dir;
  const std::string path = dir.file("model.gfgp");
  const est::GpModel m = smallModel();
  cli::writeModelFile(path, m);
  const est::GpModel r = cli::readModelOrThrow(path);
  EXPECT_EQ(est::serialiseGpModel(r), est::serialiseGpModel(m));
}

TEST(ModelWriter, readThrowsTheReadersErrorAndWriteNamesItsFile) {
  const TempDir dir;
  const std::string path = dir.file("trunc.gfgp");
  auto bytes = est::serialiseGpModel(smallModel());
  bytes.resize(bytes.size() / 2);
  writeBytes(path, bytes);
  try {
    (void)cli::readModelOrThrow(path);
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(e.what(), readError(path));
  }
  EXPECT_THROW((void)cli::readModelOrThrow(dir.file("missing.gfgp")), std::runtime_error);
  try {
    cli::writeModelFile("/nonexistent/dir/m.gfgp", smallModel());
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()).rfind("/nonexistent/dir/m.gfgp.tmp: ", 0), 0u) << e.what();
  }
}
