// SPDX-License-Identifier: MIT
// tools/model_file: SHA-256 and atomic write / validated read of frozen GP models.
#include "tools/model_file.hpp"

#include <gtest/gtest.h>

#include <unistd.h>
#include <cstdio>
#include <fstream>
#include <string>

#include "estimators/gp_model_format.hpp"
#include "estimators/gp_train.hpp"

namespace cli = gripforce::cli;
namespace est = gripforce::est;

namespace {

std::string tmpPath(const char* name) { return "/tmp/gripforce_" + std::to_string(::getpid()) + "_" + name; }

est::GpModel smallModel() {
  est::GpModel m;
  est::GpTrainConfig c;
  c.optimize = false;
  c.initial = est::paperHyper(2);
  for (auto& j : m.jaws) j = est::trainJaw({0.0, 0.0, 0.5, 0.01, 1.0, 0.03}, {0.0, 1.0, 3.0}, 2, c);
  m.provenance.instrument = "test";
  return m;
}

}  // namespace

TEST(ModelFile, sha256MatchesFips180Vectors) {
  const std::string abc = "abc";
  EXPECT_EQ(cli::toHex(cli::sha256(reinterpret_cast<const std::uint8_t*>(abc.data()), abc.size())),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(cli::toHex(cli::sha256(nullptr, 0)),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  const std::string two = "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";  // two blocks
  EXPECT_EQ(cli::toHex(cli::sha256(reinterpret_cast<const std::uint8_t*>(two.data()), two.size())),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  const std::string path = tmpPath("sha.txt");
  std::ofstream(path) << abc;
  EXPECT_EQ(cli::toHex(cli::sha256File(path)),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  std::remove(path.c_str());
}

TEST(ModelFile, writeThenReadRoundTrips) {
  const std::string path = tmpPath("model.gfgp");
  const est::GpModel m = smallModel();
  cli::writeModelFile(path, m);
  const est::GpModel r = cli::readModelFile(path);
  EXPECT_EQ(est::serialiseGpModel(r), est::serialiseGpModel(m));
  std::remove(path.c_str());
}

TEST(ModelFile, truncatedOrMissingFileIsRefusedWithItsName) {
  const std::string path = tmpPath("trunc.gfgp");
  auto bytes = est::serialiseGpModel(smallModel());
  bytes.resize(bytes.size() / 2);
  std::FILE* f = std::fopen(path.c_str(), "wb");
  std::fwrite(bytes.data(), 1, bytes.size(), f);
  std::fclose(f);
  try {
    (void)cli::readModelFile(path);
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()).rfind(path + ": ", 0), 0u) << e.what();
  }
  std::remove(path.c_str());
  EXPECT_THROW((void)cli::readModelFile(tmpPath("missing.gfgp")), std::runtime_error);
  EXPECT_THROW(cli::writeModelFile("/nonexistent/dir/m.gfgp", smallModel()), std::runtime_error);
}
