// SPDX-License-Identifier: MIT
#include "drivers/config_toml.hpp"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include "support/config_error.hpp"

#include <string>

using namespace gripforce::drv;

namespace {
using gripforce::test::configErrorOf;

ProtocolConfig protocolFrom(const std::string& text) {
  ConfigTable root = ConfigTable::parseText(text, "test.toml");
  ConfigTable t = root.table("protocol");
  ProtocolConfig c;
  readProtocolConfig(t, c);
  root.finish();
  return c;
}
}  // namespace

TEST(ConfigTable, absentProtocolTableGivesTheDefaultProtocol) {
  const ProtocolConfig c = protocolFrom("");
  const ProtocolConfig d;
  EXPECT_EQ(c.motor_base_id, d.motor_base_id);
  EXPECT_EQ(c.force_left_id, 0x210u);
  EXPECT_EQ(c.torque_scale_nm, 1e-5);
  EXPECT_EQ(c.instrument, gripforce::est::InstrumentMap{});
}

TEST(ConfigTable, readsEveryProtocolKey) {
  const ProtocolConfig c = protocolFrom(R"([protocol]
motor_base_id = 0x400
sensor_id = 0x500
force_left_id = 0x510
force_right_id = 0x511
position_scale_rad = 2e-6
torque_scale_nm = 1e-4
force_scale_n = 2e-3
sigma_scale_n = 5e-4
latency_scale_us = 1
jaw_left_motor = 3
jaw_right_motor = 2
wrist_motor = 0
)");
  EXPECT_EQ(c.motor_base_id, 0x400u);
  EXPECT_EQ(c.sensor_id, 0x500u);
  EXPECT_EQ(c.force_right_id, 0x511u);
  EXPECT_EQ(c.position_scale_rad, 2e-6);
  EXPECT_EQ(c.latency_scale_us, 1.0);
  EXPECT_EQ(c.instrument.jaw_motor[0], 3);
  EXPECT_EQ(c.instrument.jaw_motor[1], 2);
  EXPECT_EQ(c.instrument.wrist_motor, 0);
}

TEST(ConfigTable, unknownKeyNamesFileLineAndKey) {
  const std::string e =
      configErrorOf([] { protocolFrom("[protocol]\nmotor_base_id = 0x110\ntorque_scale = 1e-5\n"); });
  EXPECT_NE(e.find("test.toml:3:"), std::string::npos) << e;
  EXPECT_NE(e.find("protocol.torque_scale: unknown key"), std::string::npos) << e;
}

TEST(ConfigTable, unknownTopLevelTableIsAnError) {
  const std::string e = configErrorOf([] { protocolFrom("[protocl]\nx = 1\n"); });
  EXPECT_NE(e.find("test.toml:1:"), std::string::npos) << e;
  EXPECT_NE(e.find("protocl: unknown key"), std::string::npos) << e;
}

TEST(ConfigTable, outOfRangeValueNamesLineAndKey) {
  const std::string e = configErrorOf([] { protocolFrom("[protocol]\n\nforce_left_id = 0x800\n"); });
  EXPECT_NE(e.find("test.toml:3:"), std::string::npos) << e;
  EXPECT_NE(e.find("protocol.force_left_id: must be in [0, 2047]"), std::string::npos) << e;
}

TEST(ConfigTable, wrongTypeIsAnError) {
  const std::string e = configErrorOf([] { protocolFrom("[protocol]\ntorque_scale_nm = \"big\"\n"); });
  EXPECT_NE(e.find("test.toml:2:"), std::string::npos) << e;
  EXPECT_NE(e.find("must be a number"), std::string::npos) << e;
}

TEST(ConfigTable, badChoiceListsTheChoices) {
  const std::string e = configErrorOf([] {
    ConfigTable root = ConfigTable::parseText("[t]\nmode = \"sensor\"\n", "test.toml");
    ConfigTable t = root.table("t");
    (void)t.readChoice("mode", {"current", "command"}, 0);
  });
  EXPECT_NE(e.find("test.toml:2:"), std::string::npos) << e;
  EXPECT_NE(e.find("\"sensor\" is not one of \"current\", \"command\""), std::string::npos) << e;
}

TEST(ConfigTable, removedTorqueSourceKeyIsRefused) {
  // It was parsed but changed nothing: the torque field is whatever the drives send, as in training.
  const std::string e = configErrorOf([] { protocolFrom("[protocol]\ntorque_source = \"current\"\n"); });
  EXPECT_NE(e.find("protocol.torque_source: unknown key"), std::string::npos) << e;
}

TEST(ConfigTable, collidingIdsAreRejected) {
  EXPECT_NE(configErrorOf([] { protocolFrom("[protocol]\nsensor_id = 0x112\n"); }).find("collides"),
            std::string::npos);
  EXPECT_NE(configErrorOf([] { protocolFrom("[protocol]\nforce_right_id = 0x210\n"); }).find("same ID"),
            std::string::npos);
  EXPECT_NE(configErrorOf([] { protocolFrom("[protocol]\njaw_right_motor = 2\n"); }).find("different motors"),
            std::string::npos);
}

TEST(ConfigTable, syntaxErrorNamesLine) {
  const std::string e = configErrorOf([] { protocolFrom("[protocol]\nmotor_base_id = = 3\n"); });
  EXPECT_NE(e.find("test.toml:2:"), std::string::npos) << e;
}

TEST(ConfigTable, directoryOrFifoIsRefusedNotReadAsEmpty) {
  const std::string dir = testing::TempDir();
  const std::string e = configErrorOf([&] { (void)ConfigTable::parseFile(dir); });
  EXPECT_NE(e.find(dir + ": is a directory, not a configuration file"), std::string::npos) << e;
  // A FIFO would block the reader: refused before it is opened.
  const std::string fifo = dir + "/config_toml_fifo_" + std::to_string(::getpid());
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const std::string f = configErrorOf([&] { (void)ConfigTable::parseFile(fifo); });
  ::unlink(fifo.c_str());
  EXPECT_NE(f.find(fifo + ": not a regular file"), std::string::npos) << f;
}

// toml++ 3.3.0 reaches TOML_UNREACHABLE (an abort under UBSan) testing these for whitespace (upstream issue
// 295); each must be a clean error at the right place, and non-ASCII text where TOML allows it must parse.
TEST(ConfigTable, nonAsciiCharacterWhereTomlppWouldReachUnreachableIsACleanError) {
  const struct {
    const char* text;
    const char* where;
  } cases[] = {
      {"ki\u00b2 = 1\n", "test.toml:1:3: a non-ASCII character outside a string or comment"},
      {"[t]\na = 1\u00b2\n", "test.toml:2:6: a non-ASCII character outside a string or comment"},
      {"a = \"\"\"x\\\u00b2\"\"\"\n", "test.toml:1:10: a non-ASCII character right after a backslash"},
      {"a = \"\"\"x\\\n  \u00e9\"\"\"\n",
       "test.toml:2:3: a non-ASCII character after a line-ending backslash"},
      {"\u3001 = 1\n", "test.toml:1:1: a non-ASCII character outside a string or comment"},
  };
  for (const auto& c : cases) {
    const std::string e = configErrorOf([&] { (void)ConfigTable::parseText(c.text, "test.toml"); });
    EXPECT_NE(e.find(c.where), std::string::npos) << c.text << " -> " << e;
  }
  // Where TOML allows them (strings of every kind, quoted keys, comments), and quotes inside strings that do
  // not end them: parsed as before.
  const std::string ok =
      "# \u00b5s and N\u00b7m\n"
      "a = \"\u00b2 \\\" \u00e9\"  # \u00b2\n"
      "b = '\u00b2'\n"
      "c = \"\"\"\u00b2\"\" \u00b2\"\"\"\"\n"
      "d = '''\u00b2\\'''\n"
      "\"k\u00b2\" = 1\n";
  EXPECT_EQ(configErrorOf([&] { (void)ConfigTable::parseText(ok, "test.toml"); }), "");
}

TEST(ConfigTable, missingFileIsAClearError) {
  const std::string e = configErrorOf([] { (void)ConfigTable::parseFile("/nonexistent/gripforced.toml"); });
  EXPECT_NE(e.find("/nonexistent/gripforced.toml: cannot open"), std::string::npos) << e;
}
