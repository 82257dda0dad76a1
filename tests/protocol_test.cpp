// SPDX-License-Identifier: MIT
#include "drivers/protocol.hpp"

#include <gtest/gtest.h>
#include <linux/can/error.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <string>

#include "support/alloc_counter.hpp"

using namespace gripforce::drv;
namespace est = gripforce::est;

namespace {
CanFrame classicFrame(canid_t id, std::uint8_t len) {
  CanFrame f;
  f.id = id;
  f.len = len;
  return f;
}
}  // namespace

TEST(Codec, motorFrameRoundTripsWithinOneQuantum) {
  Codec codec;
  for (std::uint8_t m = 0; m < kMotorCount; ++m) {
    MotorFeedback in{m, -0.8712345, 0.12345, static_cast<std::uint8_t>(250 + m), motor_status::kEnabled};
    CanFrame f;
    EXPECT_FALSE(codec.encodeMotor(in, f));
    EXPECT_EQ(f.id, 0x110u + m);
    EXPECT_EQ(f.len, 8);
    MotorFeedback out;
    ASSERT_EQ(codec.decodeMotor(f, out), DecodeStatus::kOk);
    EXPECT_EQ(out.motor, m);
    EXPECT_NEAR(out.position_rad, in.position_rad, 0.5e-6);
    EXPECT_NEAR(out.torque_nm, in.torque_nm, 0.5e-5);
    EXPECT_EQ(out.sequence, in.sequence);
    EXPECT_EQ(out.status, in.status);
  }
}

TEST(Codec, motorFrameBytesAreLittleEndianAsDocumented) {
  Codec codec;
  CanFrame f;
  (void)codec.encodeMotor({2, 1e-6 * 0x01020304, 1e-5 * -2, 7, 3}, f);
  const std::array<std::uint8_t, 8> expected{0x04, 0x03, 0x02, 0x01, 0xFE, 0xFF, 7, 3};
  for (int i = 0; i < 8; ++i) EXPECT_EQ(f.data[i], expected[i]) << "byte " << i;
  EXPECT_EQ(f.id, 0x112u);
}

TEST(Codec, sensorFrameRoundTripsAndUnusedBytesAreZero) {
  Codec codec;
  CanFrame f;
  EXPECT_FALSE(codec.encodeSensor({{3.2104, -0.25}, 42}, f));
  EXPECT_EQ(f.data[5], 0);
  EXPECT_EQ(f.data[6], 0);
  EXPECT_EQ(f.data[7], 0);
  SensorForce out;
  ASSERT_EQ(codec.decodeSensor(f, out), DecodeStatus::kOk);
  EXPECT_NEAR(out.force_n[0], 3.2104, 0.5e-3);
  EXPECT_NEAR(out.force_n[1], -0.25, 0.5e-3);
  EXPECT_EQ(out.sequence, 42);
}

TEST(Codec, forceFrameRoundTripsAllFields) {
  Codec codec;
  ForceEstimate in{
      1.234, 0.056, 17, force_flags::kValid | force_flags::kOutOfDistribution, est::EstimatorKind::kGp3,
      123.0};
  for (Jaw jaw : {Jaw::kLeft, Jaw::kRight}) {
    CanFrame f;
    EXPECT_FALSE(codec.encodeForce(jaw, in, f));
    EXPECT_EQ(f.id, jaw == Jaw::kLeft ? 0x210u : 0x211u);
    Jaw got_jaw{};
    ForceEstimate out;
    ASSERT_EQ(codec.decodeForce(f, got_jaw, out), DecodeStatus::kOk);
    EXPECT_EQ(got_jaw, jaw);
    EXPECT_NEAR(out.force_n, in.force_n, 0.5e-3);
    EXPECT_NEAR(out.sigma_n, in.sigma_n, 0.5e-3);
    EXPECT_EQ(out.sequence, 17);
    EXPECT_EQ(out.flags, in.flags);
    EXPECT_EQ(out.estimator, est::EstimatorKind::kGp3);
    EXPECT_DOUBLE_EQ(out.latency_us, 120.0);  // 10 µs per bit: 123 rounds to 12 bits
  }
}

TEST(Codec, unknownSigmaIsFFFF) {
  Codec codec;
  CanFrame f;
  (void)codec.encodeForce(Jaw::kLeft, {0.5, -1.0, 0, force_flags::kValid, est::EstimatorKind::kGp2, 0.0}, f);
  EXPECT_EQ(f.data[2], 0xFF);
  EXPECT_EQ(f.data[3], 0xFF);
  Jaw jaw{};
  ForceEstimate out;
  ASSERT_EQ(codec.decodeForce(f, jaw, out), DecodeStatus::kOk);
  EXPECT_LT(out.sigma_n, 0.0);
}

TEST(Codec, overflowingForceSaturatesAndSetsClampedNeverWraps) {
  Codec codec;
  for (double force : {40.0, -40.0, 1e9}) {
    CanFrame f;
    EXPECT_TRUE(
        codec.encodeForce(Jaw::kLeft, {force, 0.01, 0, force_flags::kValid, est::EstimatorKind::kGp2, 0}, f));
    Jaw jaw{};
    ForceEstimate out;
    ASSERT_EQ(codec.decodeForce(f, jaw, out), DecodeStatus::kOk);
    EXPECT_NE(out.flags & force_flags::kClamped, 0);
    EXPECT_NEAR(out.force_n, force > 0 ? 32.767 : -32.768, 1e-9);
  }
}

TEST(Codec, overflowingSigmaSaturatesBelowUnknownCode) {
  Codec codec;
  CanFrame f;
  EXPECT_TRUE(
      codec.encodeForce(Jaw::kRight, {1.0, 1000.0, 0, force_flags::kValid, est::EstimatorKind::kGp2, 0}, f));
  EXPECT_EQ(f.data[2], 0xFE);
  EXPECT_EQ(f.data[3], 0xFF);
  EXPECT_NE(f.data[5] & force_flags::kClamped, 0);
}

TEST(Codec, nanForceIsNeverValid) {
  Codec codec;
  CanFrame f;
  (void)codec.encodeForce(Jaw::kLeft,
                          {std::nan(""), 0.1, 0, force_flags::kValid, est::EstimatorKind::kGp2, 0}, f);
  EXPECT_EQ(f.data[5] & force_flags::kValid, 0);
  EXPECT_EQ(f.data[0], 0);
  EXPECT_EQ(f.data[1], 0);
}

TEST(Codec, latencySaturatesAt255WithoutClampingTheForce) {
  Codec codec;
  CanFrame f;
  EXPECT_FALSE(
      codec.encodeForce(Jaw::kLeft, {1.0, 0.1, 0, force_flags::kValid, est::EstimatorKind::kGp2, 1e6}, f));
  EXPECT_EQ(f.data[7], 255);
  EXPECT_EQ(f.data[5] & force_flags::kClamped, 0);
}

TEST(Codec, encodeForceReportsTheFlagsAsSent) {
  Codec codec;
  CanFrame f;
  std::uint8_t sent = 0;
  (void)codec.encodeForce(
      Jaw::kLeft, {std::nan(""), 1000.0, 0, force_flags::kValid, est::EstimatorKind::kGp2, 0}, f, sent);
  EXPECT_EQ(sent, f.data[5]);
  EXPECT_EQ(sent & force_flags::kValid, 0);    // NaN is never valid
  EXPECT_NE(sent & force_flags::kClamped, 0);  // σ saturated
  (void)codec.encodeForce(Jaw::kRight, {1.0, 0.1, 0, force_flags::kValid, est::EstimatorKind::kGp2, 0}, f,
                          sent);
  EXPECT_EQ(sent, force_flags::kValid);
}

TEST(Codec, setForceLatencyRewritesOnlyTheLatencyField) {
  Codec codec;
  CanFrame f;
  (void)codec.encodeForce(Jaw::kLeft, {1.0, 0.1, 7, force_flags::kValid, est::EstimatorKind::kGp2, 0}, f);
  const CanFrame before = f;
  codec.setForceLatency(f, 123.0);
  Jaw jaw{};
  ForceEstimate out;
  ASSERT_EQ(codec.decodeForce(f, jaw, out), DecodeStatus::kOk);
  EXPECT_DOUBLE_EQ(out.latency_us, 120.0);  // 12 bits of 10 µs
  for (int b = 0; b < 7; ++b) EXPECT_EQ(f.data[b], before.data[b]) << "byte " << b;
  codec.setForceLatency(f, 1e6);
  ASSERT_EQ(codec.decodeForce(f, jaw, out), DecodeStatus::kOk);
  EXPECT_DOUBLE_EQ(out.latency_us, 2550.0);  // saturates at 255 bits
  codec.setForceLatency(f, -5.0);
  ASSERT_EQ(codec.decodeForce(f, jaw, out), DecodeStatus::kOk);
  EXPECT_DOUBLE_EQ(out.latency_us, 0.0);
  codec.setForceLatency(f, std::nan(""));
  ASSERT_EQ(codec.decodeForce(f, jaw, out), DecodeStatus::kOk);
  EXPECT_DOUBLE_EQ(out.latency_us, 0.0);
}

TEST(Codec, motorTorqueOverflowSaturates) {
  Codec codec;
  CanFrame f;
  EXPECT_TRUE(codec.encodeMotor({3, 0.0, 5.0, 0, 0}, f));
  MotorFeedback out;
  ASSERT_EQ(codec.decodeMotor(f, out), DecodeStatus::kOk);
  EXPECT_NEAR(out.torque_nm, 0.32767, 1e-12);
}

TEST(Codec, everyWrongDlcIsRejected) {
  Codec codec;
  for (std::uint8_t len = 0; len <= 8; ++len) {
    for (canid_t id : {0x110u, 0x113u, 0x300u, 0x210u, 0x211u}) {
      CanFrame f = classicFrame(id, len);
      FrameKind kind{};
      const DecodeStatus expected = len == 8 ? DecodeStatus::kOk : DecodeStatus::kWrongDlc;
      EXPECT_EQ(codec.classify(f, kind), expected) << "id " << id << " len " << int(len);
      MotorFeedback m;
      if (id < 0x200 && len != 8) {
        EXPECT_EQ(codec.decodeMotor(f, m), DecodeStatus::kWrongDlc);
      }
    }
  }
}

TEST(Codec, unknownIdsAreRejected) {
  Codec codec;
  for (canid_t id : {0x000u, 0x10Fu, 0x114u, 0x212u, 0x2FFu, 0x301u, 0x7FFu}) {
    FrameKind kind{};
    EXPECT_EQ(codec.classify(classicFrame(id, 8), kind), DecodeStatus::kUnknownId) << id;
    EXPECT_EQ(kind, FrameKind::kUnknown);
  }
}

TEST(Codec, rtrErrorFdAndExtendedFramesAreNeverDecodedAsData) {
  Codec codec;
  MotorFeedback m;
  EXPECT_EQ(codec.decodeMotor(classicFrame(0x110 | CAN_RTR_FLAG, 8), m), DecodeStatus::kRemoteFrame);
  EXPECT_EQ(codec.decodeMotor(classicFrame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, 8), m), DecodeStatus::kErrorFrame);
  EXPECT_EQ(codec.decodeMotor(classicFrame(0x110 | CAN_EFF_FLAG, 8), m), DecodeStatus::kExtendedId);
  CanFrame fd = classicFrame(0x110, 8);
  fd.is_fd = true;
  EXPECT_EQ(codec.decodeMotor(fd, m), DecodeStatus::kFdFrame);
  SensorForce s;
  EXPECT_EQ(codec.decodeSensor(classicFrame(0x110, 8), s), DecodeStatus::kWrongKind);
}

TEST(Codec, configuredMapChangesIdsAndScales) {
  ProtocolConfig cfg;
  cfg.motor_base_id = 0x500;
  cfg.force_left_id = 0x600;
  cfg.force_right_id = 0x601;
  cfg.torque_scale_nm = 1e-4;
  Codec codec(cfg);
  CanFrame f;
  EXPECT_FALSE(codec.encodeMotor({1, 0.0, 3.0, 0, 0}, f));  // 3 N·m fits at 1e-4 N·m/bit
  EXPECT_EQ(f.id, 0x501u);
  MotorFeedback out;
  ASSERT_EQ(codec.decodeMotor(f, out), DecodeStatus::kOk);
  EXPECT_NEAR(out.torque_nm, 3.0, 1e-12);
  FrameKind kind{};
  EXPECT_EQ(codec.classify(classicFrame(0x110, 8), kind), DecodeStatus::kUnknownId);
}

TEST(Codec, encodeAndDecodeDoNotAllocate) {
  Codec codec;
  CanFrame f;
  MotorFeedback m;
  gripforce::test::AllocationScope scope;
  for (int i = 0; i < 100; ++i) {
    (void)codec.encodeMotor({1, i * 0.01, 0.01, static_cast<std::uint8_t>(i), 1}, f);
    (void)codec.decodeMotor(f, m);
    (void)codec.encodeForce(Jaw::kLeft, {1.0, 0.1, 0, 1, est::EstimatorKind::kGp2, 5.0}, f);
  }
  EXPECT_EQ(scope.count(), 0u);
}

// --- the DBC file agrees with the codec's signal table -----------------------------------------------------
TEST(GripforceDbc, everyMessageAndSignalMatchesTheCodecTable) {
  std::ifstream in(std::string(GRIPFORCE_SOURCE_DIR) + "/config/gripforce.dbc");
  ASSERT_TRUE(in) << "config/gripforce.dbc missing";
  // sscanf, not <regex>: GCC 12 warns falsely inside libstdc++'s regex under the sanitizer build (-Werror).
  struct Parsed {
    std::string message;
    std::uint32_t id;
    int start_bit, size_bits;
    bool is_signed;
    double scale;
    std::string unit;
  };
  std::map<std::string, Parsed> parsed;  // key "id/name"
  std::string line, message;
  std::uint32_t id = 0;
  int messages = 0;
  while (std::getline(in, line)) {
    unsigned msg_id = 0;
    int dlc = 0;
    char name[64] = {}, node[64] = {}, sign = 0, unit[16] = {};
    int start = 0, size = 0, n = 0;
    double scale = 0.0;
    if (std::sscanf(line.c_str(), "BO_ %u %63[^:]: %d %63s", &msg_id, name, &dlc, node) == 4) {
      id = msg_id;
      message = name;
      EXPECT_EQ(dlc, 8) << line;
      ++messages;
    } else if (std::sscanf(line.c_str(), " SG_ %63s : %d|%d@1%c (%lf,0) [%*[^]]] \"%n", name, &start, &size,
                           &sign, &scale, &n) == 5 &&
               n > 0) {
      std::sscanf(line.c_str() + n, "%15[^\"]", unit);
      parsed[std::to_string(id) + "/" + name] = Parsed{message, id, start, size, sign == '-', scale, unit};
    }
  }
  EXPECT_EQ(messages, 7);
  ASSERT_EQ(parsed.size(), kSignalCount);
  for (const SignalSpec& s : signalTable()) {
    const auto it = parsed.find(std::to_string(s.id) + "/" + s.name);
    ASSERT_NE(it, parsed.end()) << s.message << "." << s.name << " not in the DBC";
    EXPECT_EQ(it->second.message, s.message);
    EXPECT_EQ(it->second.start_bit, 8 * s.start_byte) << s.name;
    EXPECT_EQ(it->second.size_bits, 8 * s.size_bytes) << s.name;
    EXPECT_EQ(it->second.is_signed, s.is_signed) << s.name;
    EXPECT_DOUBLE_EQ(it->second.scale, s.scale) << s.name;
    EXPECT_EQ(it->second.unit, s.unit) << s.name;
  }
}

TEST(GripforceDbc, tableScalesAreTheDefaultConfig) {
  const ProtocolConfig cfg;
  for (const SignalSpec& s : signalTable()) {
    const std::string name = s.name;
    if (name == "Position") {
      EXPECT_EQ(s.scale, cfg.position_scale_rad);
    }
    if (name == "Torque") {
      EXPECT_EQ(s.scale, cfg.torque_scale_nm);
    }
    if (name == "Force" || name == "ForceLeft" || name == "ForceRight") {
      EXPECT_EQ(s.scale, cfg.force_scale_n);
    }
    if (name == "Sigma") {
      EXPECT_EQ(s.scale, cfg.sigma_scale_n);
    }
    if (name == "Latency") {
      EXPECT_EQ(s.scale, cfg.latency_scale_us);
    }
  }
}

TEST(GripforceDbc, encodedFramesPutEachSignalWhereTheTableSays) {
  // Encode a frame with one signal set to a distinctive raw value and check the bytes the table names.
  Codec codec;
  CanFrame f;
  (void)codec.encodeForce(Jaw::kRight, {0.0, -1.0, 0xA5, 0x5A, est::EstimatorKind::kDynamicUkf, 10.0 * 0x3C},
                          f);
  for (const SignalSpec& s : signalTable()) {
    if (s.id != 0x211) continue;
    const std::string name = s.name;
    if (name == "Sequence") {
      EXPECT_EQ(f.data[s.start_byte], 0xA5);
    }
    if (name == "Flags") {
      EXPECT_EQ(f.data[s.start_byte], 0x5A);
    }
    if (name == "EstimatorId") {
      EXPECT_EQ(f.data[s.start_byte], 5);
    }
    if (name == "Latency") {
      EXPECT_EQ(f.data[s.start_byte], 0x3C);
    }
    if (name == "Sigma") {
      EXPECT_EQ(f.data[s.start_byte], 0xFF);
    }
  }
}

TEST(GripforceDbc, sigmaRangeIsWhatTheCodecSends) {
  // The code is the truth: a σ far beyond the field saturates at the largest value that is not "unknown"
  // (raw 0xFFFF); the DBC's physical range of Sigma must end there, and docs/protocol.md says the same.
  Codec codec;
  CanFrame f;
  ASSERT_TRUE(codec.encodeForce(Jaw::kLeft, {1.0, 1e9, 0, 1, est::EstimatorKind::kGp2, 5.0}, f))
      << "a huge sigma saturates";
  Jaw jaw{};
  gripforce::drv::ForceEstimate back;
  ASSERT_EQ(codec.decodeForce(f, jaw, back), gripforce::drv::DecodeStatus::kOk);
  std::ifstream in(std::string(GRIPFORCE_SOURCE_DIR) + "/config/gripforce.dbc");
  ASSERT_TRUE(in);
  std::string line;
  int sigma_signals = 0;
  while (std::getline(in, line)) {
    double lo = -1.0, hi = -1.0;
    if (std::sscanf(line.c_str(), " SG_ Sigma : %*d|%*d@1+ (%*[^)]) [%lf|%lf]", &lo, &hi) == 2) {
      ++sigma_signals;
      EXPECT_EQ(lo, 0.0) << line;
      EXPECT_NEAR(hi, back.sigma_n, 1e-9) << line;
    }
  }
  EXPECT_EQ(sigma_signals, 2);
  std::ifstream doc(std::string(GRIPFORCE_SOURCE_DIR) + "/docs/protocol.md");
  const std::string text((std::istreambuf_iterator<char>(doc)), std::istreambuf_iterator<char>());
  char expected[32];
  std::snprintf(expected, sizeof expected, "σ 0…%.3f N", back.sigma_n);
  EXPECT_NE(text.find(expected), std::string::npos) << "docs/protocol.md should say " << expected;
}
