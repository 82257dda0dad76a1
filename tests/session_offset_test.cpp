// SPDX-License-Identifier: MIT
#include "estimators/session_offset.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>

#include "support/alloc_counter.hpp"

namespace gripforce::est {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kPeriodS = 1e-3;

// Free-motion torque of a jaw: offset + Coulomb·tanh + viscous, the model the fit assumes.
double frictionTorque(double c_nm, double v_rad_s) {
  return c_nm + 0.011 * std::tanh(v_rad_s / 0.02) + 0.014 * v_rad_s;
}

// Records what it was given and reports every output valid: the wrapper's own effect is all there is to see.
class RecordingEstimator final : public Estimator {
 public:
  [[nodiscard]] EstimatorKind kind() const override { return EstimatorKind::kGp2; }
  void reset() override { ++resets; }
  void step(const CycleInput& in, CycleOutput& out) noexcept override {
    last = in;
    ++steps;
    for (JawEstimate& j : out) j = JawEstimate{1.0, 0.1, est_flags::kValid};
  }
  [[nodiscard]] JawFlags skip(double) noexcept override { return {}; }
  CycleInput last{};
  int steps = 0;
  int resets = 0;
};

// Jaw motors sweep sinusoidally (both ways), drive torques carry per-jaw offsets.
CycleInput sweepCycle(int k, double amplitude_rad, const std::array<double, kJaws>& c_nm) {
  const InstrumentMap map;
  CycleInput in;
  in.dt_s = kPeriodS;
  const double t = k * kPeriodS, w = 2.0 * kPi * 0.5;
  for (std::size_t j = 0; j < kJaws; ++j) {
    in.position_rad[map.jaw_motor[j]] = amplitude_rad * std::sin(w * t);
    in.torque_nm[map.jaw_motor[j]] = frictionTorque(c_nm[j], amplitude_rad * w * std::cos(w * t));
  }
  in.torque_nm[map.wrist_motor] = 0.05;  // never corrected
  return in;
}

SessionOffsetConfig startupConfig() {
  SessionOffsetConfig c;
  c.mode = SessionOffsetMode::kStartup;
  c.window_s = 4.0;
  c.reference_offset_nm = {0.001, -0.002};
  return c;
}

struct Wrapped {
  RecordingEstimator* inner;
  std::unique_ptr<SessionOffsetEstimator> estimator;
};
Wrapped wrap(const SessionOffsetConfig& config) {
  auto inner = std::make_unique<RecordingEstimator>();
  RecordingEstimator* raw = inner.get();
  return {raw, std::make_unique<SessionOffsetEstimator>(std::move(inner), config, InstrumentMap{}, kPeriodS)};
}

TEST(FreeMotionFit, recoversTheOffsetFromMotionBothWays) {
  FreeMotionFit fit;
  std::uint64_t s = 12345;
  for (int k = 0; k < 4000; ++k) {
    const double v = 0.6 * std::sin(2.0 * kPi * 0.5 * k * kPeriodS);
    s = s * 6364136223846793005ULL + 1442695040888963407ULL;
    const double noise = 1e-3 * (static_cast<double>(s >> 11) / 9007199254740992.0 - 0.5);
    fit.add(v, frictionTorque(0.0042, v) + noise);
  }
  const FreeMotionFit::Result r = fit.solve();
  ASSERT_EQ(r.status, FreeMotionFitStatus::kOk);
  EXPECT_NEAR(r.offset_nm, 0.0042, 4.0 * r.offset_se_nm);
  EXPECT_LT(r.offset_se_nm, 2e-5);
  EXPECT_NEAR(r.coulomb_nm, 0.011, 5e-4);
  EXPECT_NEAR(r.viscous_nm_s, 0.014, 2e-3);
  EXPECT_GT(r.forward_cycles, 1000);
  EXPECT_GT(r.backward_cycles, 1000);
}

TEST(FreeMotionFit, restCyclesAreLeftOutOfTheFit) {
  FreeMotionFit with_rest, without;
  for (int k = 0; k < 3000; ++k) {
    const double v = 0.6 * std::sin(2.0 * kPi * 0.5 * k * kPeriodS);
    with_rest.add(v, frictionTorque(0.003, v));
    without.add(v, frictionTorque(0.003, v));
    with_rest.add(0.01, 0.09);  // at rest, anywhere in the stiction band
  }
  EXPECT_EQ(with_rest.solve().offset_nm, without.solve().offset_nm);
  EXPECT_EQ(with_rest.solve().forward_cycles, without.solve().forward_cycles);
}

TEST(FreeMotionFit, motionOneWayOnlyHasNoOffset) {
  FreeMotionFit fit;
  for (int k = 0; k < 3000; ++k) fit.add(0.3 + 0.1 * std::sin(k * 0.01), frictionTorque(0.003, 0.3));
  EXPECT_EQ(fit.solve().status, FreeMotionFitStatus::kTooFewBackward);
  FreeMotionFit none;
  EXPECT_EQ(none.solve().status, FreeMotionFitStatus::kTooFewForward);
}

TEST(FreeMotionFit, torqueThatIsNotFrictionAloneIsRefused) {
  FreeMotionFit fit;
  for (int k = 0; k < 4000; ++k) {
    const double v = 0.6 * std::sin(2.0 * kPi * 0.5 * k * kPeriodS);
    const double grip_nm = 0.03 * std::max(0.0, std::sin(2.0 * kPi * 0.37 * k * kPeriodS));  // ≈ 2 N squeezes
    fit.add(v, frictionTorque(0.003, v) + grip_nm);
  }
  const FreeMotionFit::Result r = fit.solve();
  EXPECT_EQ(r.status, FreeMotionFitStatus::kPoorFit);
  EXPECT_GT(r.residual_rms_nm, SessionOffsetConfig{}.max_residual_rms_nm);
}

TEST(SessionOffsetEstimator, startupWindowIsUncalibratedThenTheOffsetIsSubtracted) {
  const SessionOffsetConfig config = startupConfig();
  Wrapped w = wrap(config);
  const std::array<double, kJaws> c_session = {0.006, 0.001};  // δ = +5 mN·m left, +3 mN·m right
  CycleOutput out{};
  int k = 0;
  for (; w.estimator->sessionOffset()->state[0] == SessionOffsetState::kCalibrating && k < 5000; ++k) {
    const CycleInput in = sweepCycle(k, 0.4, c_session);
    w.estimator->step(in, out);
    // The inner estimator sees the raw torque while the window runs, and no output is valid.
    ASSERT_EQ(w.inner->last.torque_nm, in.torque_nm);
    for (const JawEstimate& j : out) {
      ASSERT_TRUE(j.flags & est_flags::kUncalibrated);
      ASSERT_FALSE(j.flags & est_flags::kValid);
    }
  }
  EXPECT_NEAR(k, 4000, 1);  // window_s of 1 ms cycles (the float sum of dt_s may need one more)
  const SessionOffsetStatus& s = *w.estimator->sessionOffset();
  ASSERT_EQ(s.state[0], SessionOffsetState::kCalibrated);
  ASSERT_EQ(s.state[1], SessionOffsetState::kCalibrated);
  EXPECT_NEAR(s.offset_nm[0], 0.005, 1e-5);
  EXPECT_NEAR(s.offset_nm[1], 0.003, 1e-5);
  EXPECT_EQ(w.inner->resets, 2);  // construction, then the end of the window (filters restart corrected)

  const CycleInput in = sweepCycle(k, 0.4, c_session);
  w.estimator->step(in, out);
  const InstrumentMap map;
  for (std::size_t j = 0; j < kJaws; ++j) {
    EXPECT_DOUBLE_EQ(w.inner->last.torque_nm[map.jaw_motor[j]],
                     in.torque_nm[map.jaw_motor[j]] - s.offset_nm[j]);
    EXPECT_EQ(out[j].flags, est_flags::kValid);
  }
  EXPECT_EQ(w.inner->last.torque_nm[map.wrist_motor], in.torque_nm[map.wrist_motor]);
  EXPECT_EQ(w.inner->last.position_rad, in.position_rad);
}

TEST(SessionOffsetEstimator, aJawThatDoesNotMoveStaysUncalibratedForTheRun) {
  Wrapped w = wrap(startupConfig());
  CycleOutput out{};
  for (int k = 0; k < 20000; ++k) {
    CycleInput in = sweepCycle(k, 0.4, {0.001, -0.002});
    in.position_rad[InstrumentMap{}.jaw_motor[1]] = 0.3;  // the right jaw held still
    w.estimator->step(in, out);
  }
  const SessionOffsetStatus& s = *w.estimator->sessionOffset();
  EXPECT_EQ(s.state[0], SessionOffsetState::kCalibrated);
  EXPECT_EQ(s.state[1], SessionOffsetState::kFailed);
  EXPECT_EQ(s.fit[1].status, FreeMotionFitStatus::kTooFewForward);
  EXPECT_EQ(out[0].flags, est_flags::kValid);
  EXPECT_EQ(out[1].flags, est_flags::kUncalibrated);
  EXPECT_TRUE(w.estimator->skip(kPeriodS)[1] & est_flags::kUncalibrated);
}

TEST(SessionOffsetEstimator, anOffsetBeyondTheBoundFails) {
  SessionOffsetConfig config = startupConfig();
  config.max_offset_nm = 0.004;
  Wrapped w = wrap(config);
  CycleOutput out{};
  for (int k = 0; k < 4001; ++k) w.estimator->step(sweepCycle(k, 0.4, {0.006, 0.0}), out);  // δ 5, 2 mN·m
  const SessionOffsetStatus& s = *w.estimator->sessionOffset();
  EXPECT_EQ(s.fit[0].status, FreeMotionFitStatus::kTooLarge);
  EXPECT_EQ(s.state[0], SessionOffsetState::kFailed);
  EXPECT_EQ(s.offset_nm[0], 0.0);
  EXPECT_EQ(s.state[1], SessionOffsetState::kCalibrated);
  EXPECT_FALSE(out[0].flags & est_flags::kValid);
}

TEST(SessionOffsetEstimator, lostCyclesCountAsWindowTime) {
  Wrapped w = wrap(startupConfig());
  CycleOutput out{};
  int k = 0;
  for (; k < 3000; ++k) w.estimator->step(sweepCycle(k, 0.4, {0.001, -0.002}), out);
  for (int i = 0; i < 1000; ++i) (void)w.estimator->skip(kPeriodS);
  EXPECT_EQ(w.estimator->sessionOffset()->state[0], SessionOffsetState::kCalibrating);
  w.estimator->step(sweepCycle(k + 1000, 0.4, {0.001, -0.002}), out);
  EXPECT_EQ(w.estimator->sessionOffset()->state[0], SessionOffsetState::kCalibrated);
}

TEST(SessionOffsetEstimator, fixedModeSubtractsTheConfiguredOffsetFromTheFirstCycle) {
  SessionOffsetConfig config;
  config.mode = SessionOffsetMode::kFixed;
  config.torque_offset_nm = {0.004, -0.001};
  Wrapped w = wrap(config);
  CycleOutput out{};
  const CycleInput in = sweepCycle(7, 0.4, {0.0, 0.0});
  w.estimator->step(in, out);
  const InstrumentMap map;
  EXPECT_DOUBLE_EQ(w.inner->last.torque_nm[map.jaw_motor[0]], in.torque_nm[map.jaw_motor[0]] - 0.004);
  EXPECT_DOUBLE_EQ(w.inner->last.torque_nm[map.jaw_motor[1]], in.torque_nm[map.jaw_motor[1]] + 0.001);
  EXPECT_EQ(out[0].flags, est_flags::kValid);
  EXPECT_EQ(w.estimator->sessionOffset()->state[0], SessionOffsetState::kFixed);
}

TEST(SessionOffsetEstimator, resetRestartsTheWindowAndAReloadKeepsTheCalibration) {
  Wrapped w = wrap(startupConfig());
  CycleOutput out{};
  for (int k = 0; k < 4001; ++k) w.estimator->step(sweepCycle(k, 0.4, {0.004, 0.0}), out);
  const SessionOffsetStatus calibrated = *w.estimator->sessionOffset();
  ASSERT_EQ(calibrated.state[0], SessionOffsetState::kCalibrated);

  // A hot reload: the new estimator takes the finished calibration, with no new window.
  Wrapped reloaded = wrap(startupConfig());
  reloaded.estimator->continueSession(calibrated);
  reloaded.estimator->step(sweepCycle(0, 0.4, {0.004, 0.0}), out);
  EXPECT_EQ(out[0].flags, est_flags::kValid);
  EXPECT_EQ(reloaded.estimator->sessionOffset()->offset_nm, calibrated.offset_nm);

  // A restart of the run (reset) calibrates again.
  w.estimator->reset();
  EXPECT_EQ(w.estimator->sessionOffset()->state[0], SessionOffsetState::kCalibrating);
  w.estimator->step(sweepCycle(0, 0.4, {0.004, 0.0}), out);
  EXPECT_TRUE(out[0].flags & est_flags::kUncalibrated);
}

TEST(SessionOffsetEstimator, aReloadDuringTheWindowContinuesItWithoutRestarting) {
  Wrapped w = wrap(startupConfig());
  CycleOutput out{};
  int k = 0;
  for (; k < 2500; ++k) w.estimator->step(sweepCycle(k, 0.4, {0.004, 0.0}), out);
  ASSERT_EQ(w.estimator->sessionOffset()->state[0], SessionOffsetState::kCalibrating);
  Wrapped reloaded = wrap(startupConfig());
  reloaded.estimator->continueSession(*w.estimator->sessionOffset());
  // The remaining 1.5 s of the 4 s window, not a new 4 s one: the same fit as without the reload.
  for (; k < 4001; ++k) {
    w.estimator->step(sweepCycle(k, 0.4, {0.004, 0.0}), out);
    reloaded.estimator->step(sweepCycle(k, 0.4, {0.004, 0.0}), out);
  }
  ASSERT_EQ(reloaded.estimator->sessionOffset()->state[0], SessionOffsetState::kCalibrated);
  EXPECT_EQ(reloaded.estimator->sessionOffset()->offset_nm, w.estimator->sessionOffset()->offset_nm);
}

TEST(SessionOffsetEstimator, cyclesOfADriveThatIsNotReadyAreNotFitted) {
  Wrapped w = wrap(startupConfig());
  CycleOutput out{};
  for (int k = 0; k < 4001; ++k) {
    CycleInput in = sweepCycle(k, 0.4, {0.001, -0.002});
    in.jaw_inputs_ready[1] = false;  // the right jaw's drive faulted or disabled throughout
    w.estimator->step(in, out);
  }
  const SessionOffsetStatus& s = *w.estimator->sessionOffset();
  EXPECT_EQ(s.state[0], SessionOffsetState::kCalibrated);
  EXPECT_EQ(s.state[1], SessionOffsetState::kFailed);
  EXPECT_EQ(s.fit[1].forward_cycles + s.fit[1].backward_cycles, 0);
}

TEST(SessionOffsetEstimator, theWindowItsFitAndTheCorrectedCyclesAllocateNothing) {
  Wrapped w = wrap(startupConfig());
  CycleOutput out{};
  const test::AllocationScope scope;
  for (int k = 0; k < 6000; ++k) {
    w.estimator->step(sweepCycle(k, 0.4, {0.004, 0.0}), out);
    if (k % 100 == 0) (void)w.estimator->skip(kPeriodS);
  }
  EXPECT_EQ(scope.count(), 0u);
  EXPECT_EQ(w.estimator->sessionOffset()->state[0], SessionOffsetState::kCalibrated);
}

TEST(SessionOffsetConfig, validationNamesTheBadKey) {
  SessionOffsetConfig c;
  EXPECT_EQ(validateSessionOffsetConfig(c), "");
  c.window_s = 0.0;
  EXPECT_NE(validateSessionOffsetConfig(c).find("window_s"), std::string::npos);
  c = SessionOffsetConfig{};
  c.min_cycles_per_direction = 3;
  EXPECT_NE(validateSessionOffsetConfig(c).find("min_cycles_per_direction"), std::string::npos);
}

}  // namespace
}  // namespace gripforce::est
