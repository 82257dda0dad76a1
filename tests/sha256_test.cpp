// SPDX-License-Identifier: MIT
#include "tools/sha256.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <string>

#include "support/temp_dir.hpp"

namespace cli = gripforce::cli;
using gripforce::test::TempDir;

TEST(Sha256, matchesFips180VectorsForBuffersAndFiles) {
  const std::string abc = "abc";
  EXPECT_EQ(cli::toHex(cli::sha256(reinterpret_cast<const std::uint8_t*>(abc.data()), abc.size())),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(cli::toHex(cli::sha256(nullptr, 0)),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  const std::string two = "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";  // two blocks
  EXPECT_EQ(cli::toHex(cli::sha256(reinterpret_cast<const std::uint8_t*>(two.data()), two.size())),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  const TempDir dir;
  const std::string path = dir.file("sha.txt");
  std::ofstream(path) << abc;
  EXPECT_EQ(cli::toHex(cli::sha256File(path)),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}
