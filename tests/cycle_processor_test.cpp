// SPDX-License-Identifier: MIT
#include "daemon/cycle_processor.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "support/alloc_counter.hpp"

using namespace gripforce;
using daemon::rt::CycleEvent;
using daemon::rt::CycleProcessor;
using daemon::rt::ForceFrames;
using daemon::rt::MotorCycle;

namespace {
// A transparent estimator: force = jaw motor torque × 10, σ = 0.1; records what it was called with.
class FakeEstimator final : public est::Estimator {
 public:
  est::EstimatorKind kind() const override { return est::EstimatorKind::kGp3; }
  void reset() override { ++resets; }
  void step(const est::CycleInput& in, est::CycleOutput& out) noexcept override {
    ++steps;
    last_dt = in.dt_s;
    for (std::size_t j = 0; j < 2; ++j) {
      out[j] = est::JawEstimate{in.torque_nm[2 + j] * 10.0, 0.1,
                                static_cast<std::uint8_t>(est::est_flags::kValid | extra_flags)};
    }
    if (nan) out[0].force_n = std::nan("");
  }
  est::JawFlags skip(double dt_s) noexcept override {
    ++skips;
    last_dt = dt_s;
    return skip_flags;
  }
  est::JawFlags skip_flags{};
  int steps = 0, skips = 0, resets = 0;
  double last_dt = 0.0;
  std::uint8_t extra_flags = 0;
  bool nan = false;
};

MotorCycle cycle(std::uint8_t seq, double tau_left, double tau_right, std::uint8_t mask = 0x0F) {
  MotorCycle c;
  c.sequence = seq;
  c.received_mask = mask;
  for (std::uint8_t m = 0; m < 4; ++m)
    c.motor[m] = drv::MotorFeedback{m, 0.0, 0.0, seq, drv::motor_status::kEnabled};
  c.motor[2].torque_nm = tau_left;
  c.motor[3].torque_nm = tau_right;
  return c;
}

drv::ForceEstimate decode(const drv::CanFrame& f) {
  drv::Codec codec;
  drv::Jaw jaw{};
  drv::ForceEstimate fe;
  EXPECT_EQ(codec.decodeForce(f, jaw, fe), drv::DecodeStatus::kOk);
  return fe;
}
// The processor under test with a fake estimator attached, at 1 kHz.
class CycleProcessorTest : public ::testing::Test {
 protected:
  CycleProcessorTest() { p.setEstimator(&e); }
  drv::Codec codec;
  CycleProcessor p{codec, 1e-3};
  FakeEstimator e;
  ForceFrames frames;
};
}  // namespace

TEST_F(CycleProcessorTest, completeCycleRunsTheEstimatorAndEncodesBothJaws) {
  (void)p.process(CycleEvent::kComplete, cycle(42, 0.1, 0.2), false, 0.0, frames);
  EXPECT_EQ(e.steps, 1);
  EXPECT_DOUBLE_EQ(e.last_dt, 1e-3);
  EXPECT_EQ(frames[0].id, 0x210u);
  EXPECT_EQ(frames[1].id, 0x211u);
  const auto l = decode(frames[0]);
  const auto r = decode(frames[1]);
  EXPECT_NEAR(l.force_n, 1.0, 1e-3);
  EXPECT_NEAR(r.force_n, 2.0, 1e-3);
  EXPECT_NEAR(l.sigma_n, 0.1, 1e-3);
  EXPECT_EQ(l.sequence, 42);
  EXPECT_EQ(l.flags, drv::force_flags::kValid);
  EXPECT_EQ(l.estimator, est::EstimatorKind::kGp3);
}

TEST_F(CycleProcessorTest, staleCycleHoldsLastGoodForceAndIsNeverValid) {
  (void)p.process(CycleEvent::kComplete, cycle(1, 0.1, 0.2), false, 0.0, frames);
  (void)p.process(CycleEvent::kStale, cycle(2, 0.3, 0.3, 0x03), false, 0.0, frames);
  EXPECT_EQ(e.skips, 1);
  const auto l = decode(frames[0]);
  EXPECT_NEAR(l.force_n, 1.0, 1e-3);  // held
  EXPECT_EQ(l.sequence, 2);
  EXPECT_EQ(l.flags & drv::force_flags::kValid, 0);
  EXPECT_NE(l.flags & drv::force_flags::kStale, 0);
}

TEST_F(CycleProcessorTest, flagsTheEstimatorRaisesWhilePredictingAreSentOnTheStaleCycle) {
  (void)p.process(CycleEvent::kComplete, cycle(1, 0.1, 0.2), false, 0.0, frames);
  e.skip_flags = {0, est::est_flags::kDegraded};  // the right jaw's filter failed to predict
  (void)p.process(CycleEvent::kStale, cycle(2, 0.3, 0.3, 0x03), false, 0.0, frames);
  EXPECT_EQ(decode(frames[0]).flags & drv::force_flags::kDegraded, 0);
  EXPECT_NE(decode(frames[1]).flags & drv::force_flags::kDegraded, 0);
  EXPECT_EQ(decode(frames[1]).flags & drv::force_flags::kValid, 0);
}

TEST_F(CycleProcessorTest, skippedCyclesLengthenTheTimeStep) {
  MotorCycle c = cycle(9, 0.0, 0.0);
  c.skipped_before = 3;
  (void)p.process(CycleEvent::kComplete, c, false, 0.0, frames);
  EXPECT_DOUBLE_EQ(e.last_dt, 4e-3);
}

TEST_F(CycleProcessorTest, driveFaultMakesTheOutputInvalidAndDegraded) {
  MotorCycle c = cycle(5, 0.1, 0.1);
  c.motor[3].status |= drv::motor_status::kFault;
  (void)p.process(CycleEvent::kComplete, c, false, 0.0, frames);
  for (const auto& f : frames) {
    EXPECT_EQ(decode(f).flags & drv::force_flags::kValid, 0);
    EXPECT_NE(decode(f).flags & drv::force_flags::kDegraded, 0);
  }
}

TEST(CycleProcessor, noEstimatorGivesDegradedInvalidFrames) {
  drv::Codec codec;
  CycleProcessor p(codec, 1e-3);
  ForceFrames frames;
  (void)p.process(CycleEvent::kComplete, cycle(5, 0.1, 0.1), false, 0.0, frames);
  const auto l = decode(frames[0]);
  EXPECT_EQ(l.flags & drv::force_flags::kValid, 0);
  EXPECT_NE(l.flags & drv::force_flags::kDegraded, 0);
  EXPECT_EQ(l.estimator, est::EstimatorKind::kNone);
  EXPECT_LT(l.sigma_n, 0.0);
}

TEST(CycleProcessor, nonFiniteEstimateIsNeverValid) {
  drv::Codec codec;
  CycleProcessor p(codec, 1e-3);
  FakeEstimator e;
  e.nan = true;
  p.setEstimator(&e);
  ForceFrames frames;
  (void)p.process(CycleEvent::kComplete, cycle(5, 0.1, 0.1), false, 0.0, frames);
  EXPECT_EQ(decode(frames[0]).flags & drv::force_flags::kValid, 0);
  EXPECT_NE(decode(frames[1]).flags & drv::force_flags::kValid, 0);
}

TEST(CycleProcessor, overrunAndEstimatorFlagsAreCarried) {
  drv::Codec codec;
  CycleProcessor p(codec, 1e-3);
  FakeEstimator e;
  e.extra_flags = est::est_flags::kOutOfDistribution;
  p.setEstimator(&e);
  ForceFrames frames;
  (void)p.process(CycleEvent::kComplete, cycle(5, 0.1, 0.1), true, 0.0, frames);
  const auto l = decode(frames[0]);
  EXPECT_NE(l.flags & drv::force_flags::kOverrun, 0);
  EXPECT_NE(l.flags & drv::force_flags::kOutOfDistribution, 0);
  EXPECT_NE(l.flags & drv::force_flags::kValid, 0);
}

TEST(CycleProcessor, latencyIsEncodedIntoBothFramesAndSaturates) {
  drv::Codec codec;
  CycleProcessor p(codec, 1e-3);
  ForceFrames frames;
  (void)p.process(CycleEvent::kComplete, cycle(5, 0.1, 0.1), false, 123.0, frames);
  EXPECT_DOUBLE_EQ(decode(frames[0]).latency_us, 120.0);  // 12 bits of 10 µs
  EXPECT_DOUBLE_EQ(decode(frames[1]).latency_us, 120.0);
  (void)p.process(CycleEvent::kComplete, cycle(6, 0.1, 0.1), false, 1e6, frames);
  EXPECT_DOUBLE_EQ(decode(frames[1]).latency_us, 2550.0);  // 255 bits
}

TEST_F(CycleProcessorTest, returnedFlagsAreTheFlagsAsSent) {
  // 40 N left does not fit the ±32.767 N field: the frame is clamped, and the returned estimate says so.
  const est::CycleOutput& out = p.process(CycleEvent::kComplete, cycle(5, 4.0, 0.1), true, 0.0, frames);
  for (std::size_t j = 0; j < 2; ++j) EXPECT_EQ(out[j].flags, decode(frames[j]).flags) << "jaw " << j;
  EXPECT_NE(out[0].flags & drv::force_flags::kClamped, 0);
  EXPECT_EQ(out[1].flags & drv::force_flags::kClamped, 0);
  EXPECT_NE(out[1].flags & drv::force_flags::kOverrun, 0);
}

TEST_F(CycleProcessorTest, processDoesNotAllocate) {
  const MotorCycle c = cycle(5, 0.1, 0.1);
  test::AllocationScope scope;
  for (int i = 0; i < 1000; ++i)
    (void)p.process(i % 3 ? CycleEvent::kComplete : CycleEvent::kStale, c, false, 0.0, frames);
  EXPECT_EQ(scope.count(), 0u);
}

TEST_F(CycleProcessorTest, disabledJawDriveMakesOnlyThatJawInvalid) {
  MotorCycle c = cycle(3, 0.1, 0.2);
  c.motor[3].status = 0;  // right jaw's drive reports not enabled: its torque says nothing
  (void)p.process(CycleEvent::kComplete, c, false, 0.0, frames);
  EXPECT_EQ(decode(frames[0]).flags, drv::force_flags::kValid);
  EXPECT_EQ(decode(frames[1]).flags & drv::force_flags::kValid, 0);
  EXPECT_NE(decode(frames[1]).flags & drv::force_flags::kDegraded, 0);
}

TEST_F(CycleProcessorTest, disabledWristOrRollDriveLeavesBothJawsValid) {
  MotorCycle c = cycle(3, 0.1, 0.2);
  c.motor[0].status = 0;
  c.motor[1].status = 0;  // encoders still give position
  (void)p.process(CycleEvent::kComplete, c, false, 0.0, frames);
  EXPECT_EQ(decode(frames[0]).flags, drv::force_flags::kValid);
  EXPECT_EQ(decode(frames[1]).flags, drv::force_flags::kValid);
}

TEST_F(CycleProcessorTest, faultOnAnyDriveMakesBothJawsInvalid) {
  for (std::size_t m = 0; m < drv::kMotorCount; ++m) {
    MotorCycle c = cycle(4, 0.1, 0.2);
    c.motor[m].status = drv::motor_status::kEnabled | drv::motor_status::kFault;
    (void)p.process(CycleEvent::kComplete, c, false, 0.0, frames);
    for (std::size_t j = 0; j < 2; ++j) {
      EXPECT_EQ(decode(frames[j]).flags & drv::force_flags::kValid, 0) << "fault on motor " << m;
      EXPECT_NE(decode(frames[j]).flags & drv::force_flags::kDegraded, 0);
    }
  }
}

TEST_F(CycleProcessorTest, inconsistentCycleIsNotEstimatedHoldsAndIsFlagged) {
  (void)p.process(CycleEvent::kComplete, cycle(1, 0.1, 0.2), false, 0.0, frames);
  MotorCycle c = cycle(2, 0.3, 0.3);
  c.conflict_mask = 0b0100;
  (void)p.process(CycleEvent::kInconsistent, c, false, 0.0, frames);
  EXPECT_EQ(e.steps, 1);
  EXPECT_EQ(e.skips, 1);
  const auto l = decode(frames[0]);
  EXPECT_NEAR(l.force_n, 1.0, 1e-3);  // held
  EXPECT_EQ(l.flags & drv::force_flags::kValid, 0);
  EXPECT_NE(l.flags & drv::force_flags::kInconsistent, 0);
  EXPECT_NE(l.flags & drv::force_flags::kStale, 0);
}
