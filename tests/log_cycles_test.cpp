// SPDX-License-Identifier: MIT
// tools/recording: pairing motor and force-sensor frames of a candump log into cycles by sequence number;
// tools/gp_dataset: GP training sets from one or several recordings.
#include "tools/log_cycles.hpp"

#include <gtest/gtest.h>

#include <unistd.h>
#include <array>
#include <cmath>
#include <cstdio>
#include <string>

#include "drivers/candump_log.hpp"
#include "drivers/protocol.hpp"
#include "estimators/gp_features.hpp"
#include "tools/gp_dataset.hpp"

namespace drv = gripforce::drv;
namespace est = gripforce::est;
using gripforce::cli::GpDataset;
using gripforce::cli::loadRecording;
using gripforce::cli::Recording;

namespace {

class LogBuilder {
 public:
  explicit LogBuilder(const std::string& tag = "")
      : path_("/tmp/gripforce_recording_test_" + std::to_string(::getpid()) + tag + ".log") {
    EXPECT_TRUE(writer_.open(path_)) << writer_.error();
  }
  ~LogBuilder() { std::remove(path_.c_str()); }

  void motor(std::int64_t t_us, std::uint8_t motor, std::uint8_t seq, double q_rad, double tau_nm,
             std::uint8_t status = drv::motor_status::kEnabled) {
    drv::MotorFeedback m;
    m.motor = motor;
    m.sequence = seq;
    m.position_rad = q_rad;
    m.torque_nm = tau_nm;
    m.status = status;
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

/// One cycle of all four motors and the sensor: jaw motors 2 and 3 at q ± wrist coupling, torque and force
/// following the jaw position, so every cycle is a distinct GP sample.
void writeCycle(LogBuilder& log, std::int64_t t_us, int seq, double jaw_rad, double wrist_rad) {
  const auto s = static_cast<std::uint8_t>(seq % 256);
  log.motor(t_us, 0, s, 0.0, 0.0);
  log.motor(t_us + 125, 1, s, wrist_rad, 0.0);
  log.motor(t_us + 250, 2, s, jaw_rad + 0.5 * wrist_rad, 0.1 * jaw_rad);
  log.motor(t_us + 375, 3, s, -jaw_rad - 0.25 * wrist_rad, -0.1 * jaw_rad);
  log.sensor(t_us + 500, s, 2.0 * jaw_rad, -3.0 * jaw_rad);
}

double jawAt(int k) { return 0.2 * std::sin(0.05 * k) + 0.001 * k; }
double wristAt(int k) { return 0.3 * std::sin(0.021 * k); }

void expectSamePoint(const GpDataset& a, std::size_t ia, const GpDataset& b, std::size_t ib) {
  ASSERT_EQ(a.dims, b.dims);
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    for (std::size_t k = 0; k < a.dims; ++k)
      EXPECT_EQ(a.inputs[j][ia * a.dims + k], b.inputs[j][ib * b.dims + k]) << "jaw " << j << " input " << k;
    EXPECT_EQ(a.targets[j][ia], b.targets[j][ib]) << "jaw " << j;
  }
}

constexpr std::int64_t kT0_us = 1700000000000000;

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

TEST(Recording, conflictingFrameOrDriveFaultMakesACycleUnusableForTraining) {
  LogBuilder log;
  const std::int64_t t0 = 1700000000000000;
  for (std::uint8_t seq = 0; seq < 4; ++seq) {
    const std::int64_t t = t0 + seq * 1000;
    for (std::uint8_t m = 0; m < 4; ++m) {
      const std::uint8_t status = seq == 2 && m == 1 ? drv::motor_status::kEnabled | drv::motor_status::kFault
                                  : seq == 3 && m == 0 ? 0  // a disabled drive is not checked here
                                                       : drv::motor_status::kEnabled;
      log.motor(t + m, m, seq, 0.1, 0.01, status);
      if (seq == 1 && m == 2) log.motor(t + m, m, seq, 0.1, 0.02);  // a different second frame
    }
    log.sensor(t + 5, seq, 1.0, 2.0);
  }
  const Recording rec = loadRecording(log.close());
  ASSERT_EQ(rec.cycles.size(), 4u);
  EXPECT_TRUE(rec.cycles[0].usable());
  EXPECT_TRUE(rec.cycles[1].complete());
  EXPECT_EQ(rec.cycles[1].motors_conflicting, 0b0100);
  EXPECT_FALSE(rec.cycles[1].usable());
  EXPECT_FALSE(rec.cycles[2].usable());
  EXPECT_TRUE(rec.cycles[3].usable());
  EXPECT_EQ(rec.cyclesWithForce(), 2u);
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
  const auto c = gripforce::cli::fitCouplingFromRecordings({&rec, 1}, f);
  EXPECT_NEAR(c[0], 0.5, 0.05);
  EXPECT_NEAR(c[1], -0.25, 0.05);
  const auto ds = gripforce::cli::buildGpDataset(rec, f, 10);
  ASSERT_EQ(ds.size(), 30u);
  EXPECT_EQ(ds.dims, 3u);
  EXPECT_EQ(ds.labelled, 300u);
  EXPECT_NEAR(ds.targets[1][3], 0.02 * 30, 1e-3);  // every 10th labelled cycle: 0, 10, 20, 30, ...
  EXPECT_NEAR(ds.inputs[0][3 * 3 + 1], 0.001 * 30, 1e-5);
}

TEST(GpDataset, pooledLogsEqualOneLogOfTheSameCyclesForGp2) {
  // Cycles 0..149 in one log, 150..249 in another, and all 250 in a third: GP2 has no state across cycles, so
  // pooling the first two must give exactly the samples (and the coupling fit) of the third, when the first
  // log's labelled count is a multiple of the decimation (the decimation phase restarts per log).
  LogBuilder a("_a"), b("_b"), both("_ab");
  for (int k = 0; k < 250; ++k) {
    const std::int64_t t = kT0_us + k * 1000;
    writeCycle(k < 150 ? a : b, t, k < 150 ? k : k - 150, jawAt(k), wristAt(k));
    writeCycle(both, t, k, jawAt(k), wristAt(k));
  }
  const std::vector<Recording> recs = {loadRecording(a.close()), loadRecording(b.close())};
  const Recording whole = loadRecording(both.close());
  est::GpFeatureConfig f;
  f.kind = est::EstimatorKind::kGp2;
  f.coupling_compensation = true;
  f.coupling_rad_rad = gripforce::cli::fitCouplingFromRecordings(recs, f);
  const auto c_whole = gripforce::cli::fitCouplingFromRecordings({&whole, 1}, f);
  EXPECT_NEAR(f.coupling_rad_rad[0], c_whole[0], 1e-12);
  EXPECT_NEAR(f.coupling_rad_rad[1], c_whole[1], 1e-12);
  EXPECT_GT(std::abs(c_whole[0]),
            0.1);  // a real fit, not the no-wrist-motion 0 (biased: jaw and wrist correlate)

  const GpDataset pooled = gripforce::cli::buildGpDataset(recs, f, 10);
  const GpDataset one = gripforce::cli::buildGpDataset(whole, f, 10);
  ASSERT_EQ(pooled.size(), 25u);
  ASSERT_EQ(one.size(), pooled.size());
  EXPECT_EQ(pooled.labelled, 250u);
  EXPECT_EQ(pooled.cycles_used, 250u);
  for (std::size_t i = 0; i < pooled.size(); ++i) {
    SCOPED_TRACE(i);
    expectSamePoint(pooled, i, one, i);
    EXPECT_EQ(pooled.source[i], i < 15 ? 0u : 1u);
  }
  EXPECT_EQ(one.source, std::vector<std::uint32_t>(25, 0u));
}

TEST(GpDataset, velocityFilterAndTimeRestartAtEveryPooledLog) {
  // The second log starts an hour later and 5 rad away. Pooled, the second log's samples must be exactly
  // those of that log alone.
  LogBuilder a("_a"), b("_b"), both("_ab");
  for (int k = 0; k < 200; ++k) {
    const bool second = k >= 100;
    const std::int64_t t = kT0_us + k * 1000 + (second ? 3600000000LL : 0);
    const double q = jawAt(k) + (second ? 5.0 : 0.0);
    writeCycle(second ? b : a, t, second ? k - 100 : k, q, 0.0);
    writeCycle(both, t, k, q, 0.0);
  }
  const std::vector<Recording> recs = {loadRecording(a.close()), loadRecording(b.close())};
  const Recording whole = loadRecording(both.close());
  est::GpFeatureConfig f;
  f.kind = est::EstimatorKind::kGp3;
  f.velocity.sample_period_s = 1e-3;
  const GpDataset pooled = gripforce::cli::buildGpDataset(recs, f, 1);
  const GpDataset first = gripforce::cli::buildGpDataset(recs[0], f, 1);
  const GpDataset second = gripforce::cli::buildGpDataset(recs[1], f, 1);
  const GpDataset one = gripforce::cli::buildGpDataset(whole, f, 1);
  ASSERT_EQ(pooled.size(), 200u);
  ASSERT_EQ(first.size(), 100u);
  ASSERT_EQ(second.size(), 100u);
  for (std::size_t i = 0; i < 100; ++i) {
    SCOPED_TRACE(i);
    expectSamePoint(pooled, i, first, i);
    expectSamePoint(pooled, 100 + i, second, i);
  }
  // The pooled set does not carry the jump into the velocity input. Nor does the concatenated log: its
  // hour-long gap exceeds VelocityFilter::kMaxGapSteps, so the filter restarts there too.
  const std::size_t vel = 2;
  EXPECT_LT(std::abs(pooled.inputs[0][100 * 3 + vel]), 1.0);
  EXPECT_NEAR(one.inputs[0][100 * 3 + vel], pooled.inputs[0][100 * 3 + vel], 1e-12);
}

TEST(GpDataset, poolingSetsOfDifferentInputDimensionsThrows) {
  GpDataset gp2, gp3;
  gp2.dims = 2;
  gp3.dims = 3;
  EXPECT_THROW(gripforce::cli::appendGpDataset(gp2, gp3), std::invalid_argument);
  GpDataset empty;
  gripforce::cli::appendGpDataset(empty, gp3);
  EXPECT_EQ(empty.dims, 3u);
}

namespace {

std::string loadTrainingLogsError(const std::vector<std::string>& paths) {
  try {
    (void)gripforce::cli::loadTrainingLogs(paths);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "no exception";
}

}  // namespace

TEST(TrainingLogs, readsEveryLogInOrderWithTheFirstLogsPeriod) {
  LogBuilder a("_a"), b("_b");
  for (int k = 0; k < 50; ++k) writeCycle(a, kT0_us + k * 1000, k, jawAt(k), 0.0);
  for (int k = 0; k < 30; ++k) writeCycle(b, kT0_us + k * 1005, k, jawAt(k), 0.0);  // 0.5 % slower: allowed
  const auto logs = gripforce::cli::loadTrainingLogs({a.close(), b.close()});
  ASSERT_EQ(logs.recordings.size(), 2u);
  EXPECT_EQ(logs.recordings[0].cyclesWithForce(), 50u);
  EXPECT_EQ(logs.recordings[1].cyclesWithForce(), 30u);
  EXPECT_NEAR(logs.period_s, 1e-3, 1e-9);
  EXPECT_THROW((void)gripforce::cli::loadTrainingLogs({}), std::runtime_error);
}

TEST(TrainingLogs, missingUnlabelledOrOffRateSecondLogThrowsNamingIt) {
  LogBuilder good("_good"), unlabelled("_nosensor"), slow("_slow"), bad("_bad");
  for (int k = 0; k < 50; ++k) {
    writeCycle(good, kT0_us + k * 1000, k, jawAt(k), 0.0);
    writeCycle(slow, kT0_us + k * 2000, k, jawAt(k), 0.0);
    for (std::uint8_t m = 0; m < 4; ++m)
      unlabelled.motor(kT0_us + k * 1000 + m, m, static_cast<std::uint8_t>(k), 0.01 * k, 0.0);
  }
  bad.raw(kT0_us, 0x110);
  const std::string good_path = good.close();
  const std::string missing = "/nonexistent/second.log";
  std::string e = loadTrainingLogsError({good_path, missing});
  EXPECT_NE(e.find(missing), std::string::npos) << e;
  e = loadTrainingLogsError({good_path, unlabelled.close()});
  EXPECT_NE(e.find("_nosensor.log: 0 complete cycles with a force-sensor frame"), std::string::npos) << e;
  e = loadTrainingLogsError({good_path, slow.close()});
  EXPECT_NE(e.find("_slow.log: median cycle period 2.0000 ms differs from the first log's 1.0000 ms"),
            std::string::npos)
      << e;
  // A file the reader takes but that has no complete cycle at all names the file as well.
  e = loadTrainingLogsError({good_path, bad.close()});
  EXPECT_NE(e.find("_bad.log"), std::string::npos) << e;
  EXPECT_EQ(e.find(good_path), std::string::npos) << "the good first log is not blamed: " << e;
}

TEST(GpDataset, restInputSkipsItsWarmUpAndKeepsItsStateOverAnIncompleteCycle) {
  // The rest input of the training set must be what the run-time builder gives for the same cycles: the raw
  // q_m and Γ of the complete cycles only (a lost cycle keeps the state), with the samples before the motor
  // has travelled L left out of training.
  LogBuilder log;
  for (int k = 0; k < 200; ++k) {
    const std::int64_t t = kT0_us + k * 1000;
    if (k == 100) {  // incomplete: the right jaw's motor frame is lost
      log.motor(t, 0, 100, 0.0, 0.0);
      log.motor(t + 125, 1, 100, wristAt(k), 0.0);
      log.motor(t + 250, 2, 100, jawAt(k), 0.0);
      continue;
    }
    writeCycle(log, t, k, jawAt(k), wristAt(k));
  }
  const Recording rec = loadRecording(log.close());
  for (const est::RestInput kind : {est::RestInput::kTravelTorque, est::RestInput::kPlay}) {
    SCOPED_TRACE(est::toString(kind));
    est::GpFeatureConfig f;
    f.kind = est::EstimatorKind::kGp2;
    f.coupling_compensation = true;
    f.coupling_rad_rad = {0.5, -0.25};
    f.rest_input = kind;
    f.rest_travel_rad = 0.05;
    const GpDataset ds = gripforce::cli::buildGpDataset(rec, f, 1);
    EXPECT_EQ(ds.dims, 3u);
    EXPECT_EQ(ds.cycles_skipped, 1u);
    std::array<est::RestInputOperator, est::kJaws> ref{est::RestInputOperator(kind, 0.05),
                                                       est::RestInputOperator(kind, 0.05)};
    std::size_t i = 0, left_out = 0;
    for (const auto& c : rec.cycles) {
      if (!c.usable()) continue;
      std::array<double, est::kJaws> r{};
      for (std::size_t j = 0; j < est::kJaws; ++j)
        r[j] = ref[j].update(c.position_rad[2 + j], c.torque_nm[2 + j]);
      if (!(ref[0].warm() || ref[1].warm())) {
        ++left_out;
        continue;
      }
      ASSERT_LT(i, ds.size());
      for (std::size_t j = 0; j < est::kJaws; ++j) EXPECT_EQ(ds.inputs[j][3 * i + 2], r[j]) << i;
      ++i;
    }
    EXPECT_EQ(i, ds.size());
    EXPECT_GT(left_out, 0u);  // the warm-up: a few cycles of a motor moving about 0.01 rad per cycle
    EXPECT_LT(left_out, 20u);
  }
}
