// SPDX-License-Identifier: MIT
// tools/recording: pairing motor and force-sensor frames of a candump log into cycles by sequence number.
#include "tools/recording.hpp"

#include <gtest/gtest.h>

#include <unistd.h>
#include <cmath>
#include <cstdio>
#include <string>

#include "drivers/candump_log.hpp"
#include "drivers/protocol.hpp"
#include "tools/gp_dataset.hpp"

namespace drv = gripforce::drv;
using gripforce::cli::loadRecording;
using gripforce::cli::Recording;

namespace {

class LogBuilder {
 public:
  LogBuilder() : path_("/tmp/gripforce_recording_test_" + std::to_string(::getpid()) + ".log") {
    EXPECT_TRUE(writer_.open(path_)) << writer_.error();
  }
  ~LogBuilder() { std::remove(path_.c_str()); }

  void motor(std::int64_t t_us, std::uint8_t motor, std::uint8_t seq, double q_rad, double tau_nm) {
    drv::MotorFeedback m;
    m.motor = motor;
    m.sequence = seq;
    m.position_rad = q_rad;
    m.torque_nm = tau_nm;
    m.status = drv::motor_status::kEnabled;
    drv::CanFrame f;
    (void)codec_.encodeMotor(m, f);
    f.time_us = t_us;
    EXPECT_TRUE(writer_.write(f, "can0"));
  }
  void sensor(std::int64_t t_us, std::uint8_t seq, double left_n, double right_n) {
    drv::SensorForce s;
    s.sequence = seq;
    s.force_n = {left_n, right_n};
    drv::CanFrame f;
    (void)codec_.encodeSensor(s, f);
    f.time_us = t_us;
    EXPECT_TRUE(writer_.write(f, "can0"));
  }
  void raw(std::int64_t t_us, canid_t id) {
    drv::CanFrame f;
    f.id = id;
    f.len = 8;
    f.time_us = t_us;
    EXPECT_TRUE(writer_.write(f, "can0"));
  }
  const std::string& close() {
    EXPECT_TRUE(writer_.close());
    return path_;
  }

 private:
  std::string path_;
  drv::CandumpWriter writer_;
  drv::Codec codec_;
};

}  // namespace

TEST(Recording, pairsLateSensorFramesAcrossTheSequenceWrap) {
  LogBuilder log;
  const std::int64_t t0 = 1700000000000000;
  const int cycles = 600;  // more than two laps of the 8-bit counter
  for (int k = 0; k < cycles; ++k) {
    const auto seq = static_cast<std::uint8_t>(k % 256);
    const std::int64_t t = t0 + k * 1000;
    for (std::uint8_t m = 0; m < 4; ++m) log.motor(t + m, m, seq, 0.001 * k + m, 0.01 * m);
    // The sensor frame of cycle k arrives after the motor frames of cycle k + 1.
    if (k > 0) log.sensor(t + 10, static_cast<std::uint8_t>((k - 1) % 256), 0.01 * (k - 1), -0.01 * (k - 1));
  }
  const Recording rec = loadRecording(log.close());
  ASSERT_EQ(rec.cycles.size(), static_cast<std::size_t>(cycles));
  EXPECT_EQ(rec.completeCycles(), static_cast<std::size_t>(cycles));
  EXPECT_EQ(rec.cyclesWithForce(), static_cast<std::size_t>(cycles - 1));
  EXPECT_EQ(rec.orphan_sensor_frames, 0u);
  for (int k = 0; k < cycles - 1; ++k) {
    const auto& c = rec.cycles[static_cast<std::size_t>(k)];
    ASSERT_TRUE(c.has_force) << k;
    EXPECT_NEAR(c.measured_force_n[0], 0.01 * k, 1e-3) << k;
    EXPECT_NEAR(c.position_rad[2], 0.001 * k + 2, 1e-6) << k;
    EXPECT_EQ(c.sequence, k % 256);
  }
  EXPECT_NEAR(rec.medianCyclePeriod_s(), 1e-3, 1e-9);
}

TEST(Recording, countsIncompleteDuplicateOrphanAndRejectedFrames) {
  LogBuilder log;
  const std::int64_t t0 = 1700000000000000;
  for (std::uint8_t m = 0; m < 4; ++m) log.motor(t0 + m, m, 0, 0.1, 0.0);
  log.sensor(t0 + 5, 0, 1.0, 2.0);
  log.motor(t0 + 1000, 0, 1, 0.1, 0.0);  // cycle 1: motor 3 missing
  log.motor(t0 + 1001, 1, 1, 0.1, 0.0);
  log.motor(t0 + 1001, 1, 1, 0.2, 0.0);  // duplicate of motor 1
  log.motor(t0 + 1002, 2, 1, 0.1, 0.0);
  log.sensor(t0 + 1005, 1, 1.0, 2.0);
  log.sensor(t0 + 1006, 77, 1.0, 2.0);  // no cycle 77
  log.sensor(t0 + 1007, 0, 1.0, 2.0);   // cycle 0 already has its force
  log.raw(t0 + 1008, 0x123);            // not a protocol ID
  const Recording rec = loadRecording(log.close());
  ASSERT_EQ(rec.cycles.size(), 2u);
  EXPECT_TRUE(rec.cycles[0].complete());
  EXPECT_FALSE(rec.cycles[1].complete());
  EXPECT_NEAR(rec.cycles[1].position_rad[1], 0.1, 1e-9);  // the first of the duplicates is kept
  EXPECT_EQ(rec.duplicate_frames, 1u);
  EXPECT_EQ(rec.orphan_sensor_frames, 2u);
  EXPECT_EQ(rec.rejected_frames, 1u);
  EXPECT_EQ(rec.cyclesWithForce(), 1u);  // the incomplete cycle's force is not a training sample
  EXPECT_EQ(rec.frames, 13u);
}

TEST(Recording, malformedOrMissingLogThrowsNamingTheFile) {
  EXPECT_THROW((void)loadRecording("/nonexistent/x.log"), std::runtime_error);
  const std::string path = "/tmp/gripforce_recording_bad_" + std::to_string(::getpid()) + ".log";
  std::FILE* f = std::fopen(path.c_str(), "w");
  std::fputs("(1700000000.000000) can0 110#0000000000000001\n(garbage\n", f);
  std::fclose(f);
  try {
    (void)loadRecording(path);
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path + ":2"), std::string::npos) << e.what();
  }
  std::remove(path.c_str());
}

TEST(GpDataset, decimatesLabelledCompleteCyclesAndFitsCoupling) {
  LogBuilder log;
  const std::int64_t t0 = 1700000000000000;
  for (int k = 0; k < 300; ++k) {
    const auto seq = static_cast<std::uint8_t>(k % 256);
    const double wrist = 0.3 * std::sin(0.02 * k);
    const double jaw = 0.2 * std::sin(0.05 * k);
    log.motor(t0 + k * 1000, 0, seq, 0.0, 0.0);
    log.motor(t0 + k * 1000, 1, seq, wrist, 0.0);
    log.motor(t0 + k * 1000, 2, seq, jaw + 0.5 * wrist, 0.001 * k);
    log.motor(t0 + k * 1000, 3, seq, jaw - 0.25 * wrist, -0.001 * k);
    log.sensor(t0 + k * 1000 + 2, seq, 0.01 * k, 0.02 * k);
  }
  const Recording rec = loadRecording(log.close());
  gripforce::est::GpFeatureConfig f;
  f.kind = gripforce::est::EstimatorKind::kGp3;
  const auto c = gripforce::cli::fitCouplingFromRecording(rec, f);
  EXPECT_NEAR(c[0], 0.5, 0.05);
  EXPECT_NEAR(c[1], -0.25, 0.05);
  const auto ds = gripforce::cli::buildGpDataset(rec, f, 10);
  ASSERT_EQ(ds.size(), 30u);
  EXPECT_EQ(ds.dims, 3u);
  EXPECT_EQ(ds.labelled, 300u);
  EXPECT_NEAR(ds.targets[1][3], 0.02 * 30, 1e-3);  // every 10th labelled cycle: 0, 10, 20, 30, ...
  EXPECT_NEAR(ds.inputs[0][3 * 3 + 1], 0.001 * 30, 1e-5);
}
