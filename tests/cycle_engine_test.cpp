// SPDX-License-Identifier: MIT
#include "daemon/cycle_engine.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <vector>

#include "estimators/session_offset.hpp"
#include "support/alloc_counter.hpp"

using namespace gripforce;
using daemon::EstimatorExchange;
using daemon::rt::CycleEngine;
using daemon::rt::CycleEvent;
using daemon::rt::SendVerdict;

namespace {

constexpr std::int64_t kT0Ns = 5'000'000'000;  // an arbitrary start on the engine's clock
constexpr std::int64_t kMs = 1'000'000;
constexpr std::int64_t kDeadlineNs = 1'500'000;  // 1.5 periods of 1 ms (the defaults)

// A transparent estimator: force = jaw motor torque × gain; records its calls.
class FakeEstimator final : public est::Estimator {
 public:
  explicit FakeEstimator(double gain = 10.0) : gain_(gain) {}
  est::EstimatorKind kind() const override { return est::EstimatorKind::kGp2; }
  void reset() override { ++resets; }
  void step(const est::CycleInput& in, est::CycleOutput& out) noexcept override {
    ++steps;
    for (std::size_t j = 0; j < 2; ++j) {
      out[j] = est::JawEstimate{in.torque_nm[2 + j] * gain_, 0.1, est::est_flags::kValid};
    }
    if (on_step) on_step();
  }
  est::JawFlags skip(double) noexcept override {
    ++skips;
    return {};
  }
  int steps = 0, skips = 0, resets = 0;
  void (*on_step)() = nullptr;  ///< runs inside step(), i.e. while a cycle is being estimated

 private:
  double gain_;
};

daemon::DaemonConfig config() {
  daemon::DaemonConfig c;
  c.loop.control_period_us = 1000;
  c.loop.deadline_periods = 1.5;
  c.loop.resync_s = 0.1;
  return c;
}

drv::CanFrame motorFrame(std::uint8_t motor, std::uint8_t seq, double tau_nm = 0.1) {
  drv::CanFrame f;
  (void)drv::Codec{}.encodeMotor(drv::MotorFeedback{motor, 0.0, tau_nm, seq, drv::motor_status::kEnabled}, f);
  f.time_us = 1'700'000'000'000'000 + seq;  // a kernel receive time [µs, REALTIME]
  return f;
}

/// Motor frames 0..count-1 of cycle `seq` at t_ns, 10 µs apart; the event of the last one.
CycleEvent feed(CycleEngine& e, std::uint8_t seq, std::int64_t t_ns, std::size_t count = drv::kMotorCount,
                double tau_nm = 0.1) {
  CycleEvent last = CycleEvent::kNone;
  for (std::size_t m = 0; m < count; ++m) {
    last = e.onFrame(motorFrame(static_cast<std::uint8_t>(m), seq, tau_nm),
                     t_ns + static_cast<std::int64_t>(m) * 10'000);
  }
  return last;
}

drv::ForceEstimate decode(const drv::CanFrame& f) {
  drv::Jaw jaw{};
  drv::ForceEstimate fe;
  EXPECT_EQ(drv::Codec{}.decodeForce(f, jaw, fe), drv::DecodeStatus::kOk);
  return fe;
}

}  // namespace

TEST(CycleEngine, timingIsDerivedFromTheLoopConfig) {
  daemon::LoopConfig loop;
  loop.control_period_us = 4000;
  loop.deadline_periods = 2.25;
  loop.resync_s = 0.5;
  const auto t = daemon::rt::cycleTiming(loop);
  EXPECT_EQ(t.deadline_ns, 9'000'000);
  EXPECT_EQ(t.resync_ns, 500'000'000);
  EXPECT_DOUBLE_EQ(t.period_s, 4e-3);
  const CycleEngine e(config());
  EXPECT_EQ(e.timing().deadline_ns, kDeadlineNs);
}

TEST(CycleEngine, completeCycleIsEstimatedAndEncodedOnItsLastFrame) {
  CycleEngine e(config());
  FakeEstimator est;
  e.setEstimator(&est);
  EXPECT_EQ(feed(e, 7, kT0Ns, 3, 0.2), CycleEvent::kNone);
  EXPECT_EQ(e.nextDeadlineNs(), kT0Ns + kDeadlineNs);
  EXPECT_EQ(e.onFrame(motorFrame(3, 7, 0.2), kT0Ns + 30'000), CycleEvent::kComplete);
  EXPECT_EQ(est.steps, 1);
  EXPECT_EQ(e.nextDeadlineNs(), daemon::rt::kNoDeadline);
  const auto& out = e.outbox();
  EXPECT_EQ(out.event, CycleEvent::kComplete);
  EXPECT_EQ(out.frames[0].id, 0x210u);
  EXPECT_EQ(out.frames[1].id, 0x211u);
  EXPECT_EQ(out.deadline_ns, kT0Ns + kDeadlineNs);
  EXPECT_EQ(out.last_frame_kernel_us, motorFrame(3, 7).time_us);
  for (const auto& f : out.frames) {
    const auto fe = decode(f);
    EXPECT_NEAR(fe.force_n, 2.0, 1e-3);
    EXPECT_EQ(fe.sequence, 7);
    EXPECT_EQ(fe.flags, drv::force_flags::kValid);
    EXPECT_EQ(fe.latency_us, 0.0);  // stamped by the sender
  }
  EXPECT_EQ(e.counters().cycles, 1u);
  EXPECT_EQ(e.counters().complete, 1u);
  EXPECT_EQ(e.counters().stale, 0u);
}

TEST(CycleEngine, incompleteCycleGoesStaleAtItsDeadline) {
  CycleEngine e(config());
  FakeEstimator est;
  e.setEstimator(&est);
  ASSERT_EQ(feed(e, 1, kT0Ns), CycleEvent::kComplete);
  ASSERT_EQ(feed(e, 2, kT0Ns + kMs, 2), CycleEvent::kNone);
  EXPECT_EQ(e.onTick(kT0Ns + kMs + kDeadlineNs - 1), CycleEvent::kNone);
  EXPECT_EQ(e.onTick(kT0Ns + kMs + kDeadlineNs), CycleEvent::kStale);
  EXPECT_EQ(est.skips, 1);
  const auto fe = decode(e.outbox().frames[0]);
  EXPECT_EQ(fe.sequence, 2);
  EXPECT_NEAR(fe.force_n, 1.0, 1e-3);  // the last good force, held
  EXPECT_EQ(fe.flags & drv::force_flags::kValid, 0);
  EXPECT_NE(fe.flags & drv::force_flags::kStale, 0);
  EXPECT_EQ(e.assemblerCounters().stale_deadline, 1u);
  EXPECT_EQ(e.counters().stale, 1u);
  EXPECT_EQ(e.onTick(kT0Ns + 10 * kMs), CycleEvent::kNone);  // emitted once
}

TEST(CycleEngine, newerCompleteCycleOvertakesAnIncompleteOneAndTheTickSendsIt) {
  CycleEngine e(config());
  FakeEstimator est;
  e.setEstimator(&est);
  ASSERT_EQ(feed(e, 1, kT0Ns, 2), CycleEvent::kNone);
  // Cycle 2 beginning does not give up cycle 1; cycle 2 whole does.
  for (std::uint8_t m = 0; m < 3; ++m)
    EXPECT_EQ(e.onFrame(motorFrame(m, 2), kT0Ns + 500'000), CycleEvent::kNone);
  EXPECT_EQ(e.onFrame(motorFrame(3, 2), kT0Ns + 520'000), CycleEvent::kStale);  // before the deadline
  EXPECT_EQ(decode(e.outbox().frames[1]).sequence, 1);
  EXPECT_NE(decode(e.outbox().frames[1]).flags & drv::force_flags::kStale, 0);
  EXPECT_EQ(e.assemblerCounters().stale_overtaken, 1u);
  EXPECT_EQ(e.assemblerCounters().stale_deadline, 0u);
  // One emission per call: cycle 2 is due at once, and the next tick sends it.
  EXPECT_LE(e.nextDeadlineNs(), kT0Ns + 520'000);
  EXPECT_EQ(e.onTick(kT0Ns + 530'000), CycleEvent::kComplete);
  EXPECT_EQ(decode(e.outbox().frames[1]).sequence, 2);
  EXPECT_EQ(e.nextDeadlineNs(), daemon::rt::kNoDeadline);
  EXPECT_EQ(est.steps, 1);
  EXPECT_EQ(est.skips, 1);
}

TEST(CycleEngine, deadlinePassedBeforeAFrameIsHandledBeforeTheFrame) {
  CycleEngine e(config());
  FakeEstimator est;
  e.setEstimator(&est);
  ASSERT_EQ(feed(e, 1, kT0Ns, 3), CycleEvent::kNone);
  // The missing frame arrives after the deadline, and no tick ran in between: the cycle is stale, and the
  // frame cannot complete it afterwards.
  EXPECT_EQ(e.onFrame(motorFrame(3, 1), kT0Ns + kDeadlineNs + 1), CycleEvent::kStale);
  EXPECT_EQ(decode(e.outbox().frames[0]).sequence, 1);
  EXPECT_EQ(e.assemblerCounters().stale_deadline, 1u);
  EXPECT_EQ(e.assemblerCounters().late, 1u);
  EXPECT_EQ(est.steps, 0);
  EXPECT_EQ(e.nextDeadlineNs(), daemon::rt::kNoDeadline);
  // A frame of the next cycle after a passed deadline: stale by deadline (not overtaken), and it starts its
  // own.
  ASSERT_EQ(feed(e, 2, kT0Ns + 3 * kMs, 2), CycleEvent::kNone);
  EXPECT_EQ(e.onFrame(motorFrame(0, 3), kT0Ns + 3 * kMs + kDeadlineNs), CycleEvent::kStale);
  EXPECT_EQ(decode(e.outbox().frames[0]).sequence, 2);
  EXPECT_EQ(e.assemblerCounters().stale_deadline, 2u);
  EXPECT_EQ(e.assemblerCounters().stale_overtaken, 0u);
  EXPECT_EQ(e.nextDeadlineNs(), kT0Ns + 3 * kMs + 2 * kDeadlineNs);
}

TEST(CycleEngine, frameExactlyAtTheDeadlineFindsTheCycleStale) {
  CycleEngine e(config());
  ASSERT_EQ(feed(e, 1, kT0Ns, 3), CycleEvent::kNone);
  EXPECT_EQ(e.onFrame(motorFrame(3, 1), kT0Ns + kDeadlineNs - 1), CycleEvent::kComplete);
  ASSERT_EQ(feed(e, 2, kT0Ns + kMs, 3), CycleEvent::kNone);
  EXPECT_EQ(e.onFrame(motorFrame(3, 2), kT0Ns + kMs + kDeadlineNs), CycleEvent::kStale);
}

TEST(CycleEngine, silenceLongerThanResyncAcceptsAnySequence) {
  CycleEngine e(config());
  FakeEstimator est;
  e.setEstimator(&est);
  ASSERT_EQ(feed(e, 10, kT0Ns), CycleEvent::kComplete);
  // Within resync_s an older sequence is late, whole cycle dropped.
  EXPECT_EQ(feed(e, 5, kT0Ns + 50 * kMs), CycleEvent::kNone);
  EXPECT_EQ(e.assemblerCounters().late, 4u);
  // After it (drives restarted) it is accepted, and no cycles count as missed.
  EXPECT_EQ(feed(e, 5, kT0Ns + 250 * kMs), CycleEvent::kComplete);
  EXPECT_EQ(e.assemblerCounters().resyncs, 1u);
  EXPECT_EQ(e.assemblerCounters().missed_cycles, 0u);
  EXPECT_EQ(est.steps, 2);
}

TEST(CycleEngine, missedCyclesLengthenTheNextTimeStep) {
  CycleEngine e(config());
  ASSERT_EQ(feed(e, 1, kT0Ns), CycleEvent::kComplete);
  ASSERT_EQ(feed(e, 4, kT0Ns + 3 * kMs), CycleEvent::kComplete);
  EXPECT_EQ(e.assemblerCounters().missed_cycles, 2u);
}

namespace {
EstimatorExchange* g_exchange = nullptr;
est::Estimator* g_offer = nullptr;
void offerDuringStep() {
  if (g_offer != nullptr) {
    EXPECT_TRUE(g_exchange->offer(g_offer));
    g_offer = nullptr;
  }
}
}  // namespace

TEST(CycleEngine, offeredEstimatorIsTakenOnlyBetweenCycles) {
  EstimatorExchange exchange;
  FakeEstimator a(10.0), b(20.0), c(30.0);
  exchange.setInitial(&a);
  CycleEngine e(config(), &exchange);
  e.setEstimator(exchange.inUse());
  // An offer made while a cycle is being estimated (here: from inside its step) is not taken by that cycle.
  g_exchange = &exchange;
  g_offer = &b;
  a.on_step = offerDuringStep;
  ASSERT_EQ(feed(e, 1, kT0Ns), CycleEvent::kComplete);
  EXPECT_NEAR(decode(e.outbox().frames[0]).force_n, 1.0, 1e-3);  // a's
  EXPECT_EQ(a.steps, 1);
  // ... but right after it, before the next cycle.
  EXPECT_EQ(exchange.inUse(), &b);
  EXPECT_FALSE(exchange.offerPending());
  EXPECT_EQ(b.resets, 1);
  EXPECT_EQ(e.estimator(), &b);
  EXPECT_EQ(e.counters().model_swaps, 1u);
  ASSERT_EQ(feed(e, 2, kT0Ns + kMs), CycleEvent::kComplete);
  EXPECT_NEAR(decode(e.outbox().frames[0]).force_n, 2.0, 1e-3);  // b's
  EXPECT_EQ(a.steps, 1);
  EXPECT_EQ(b.steps, 1);
  // A tick takes an offer too (nothing is being estimated then), even with a cycle half assembled.
  ASSERT_EQ(feed(e, 3, kT0Ns + 2 * kMs, 2), CycleEvent::kNone);
  ASSERT_TRUE(exchange.offer(&c));
  EXPECT_EQ(e.estimator(), &b);  // frames alone never swap
  EXPECT_EQ(e.onTick(kT0Ns + 2 * kMs + 100'000), CycleEvent::kNone);
  EXPECT_EQ(e.estimator(), &c);
  EXPECT_EQ(e.onFrame(motorFrame(2, 3), kT0Ns + 2 * kMs + 200'000), CycleEvent::kNone);
  EXPECT_EQ(e.onFrame(motorFrame(3, 3), kT0Ns + 2 * kMs + 210'000), CycleEvent::kComplete);
  EXPECT_NEAR(decode(e.outbox().frames[0]).force_n, 3.0, 1e-3);  // the whole cycle by c
  EXPECT_EQ(b.steps, 1);
  EXPECT_EQ(c.steps, 1);
  EXPECT_EQ(e.counters().model_swaps, 2u);
}

TEST(CycleEngine, aReloadedEstimatorContinuesTheSessionOffsetCalibration) {
  est::SessionOffsetConfig so;
  so.mode = est::SessionOffsetMode::kStartup;
  so.window_s = 0.05;  // 50 cycles
  auto wrapped = [&so] {
    return est::SessionOffsetEstimator(std::make_unique<FakeEstimator>(), so, est::InstrumentMap{}, 1e-3);
  };
  est::SessionOffsetEstimator a = wrapped(), b = wrapped();
  EstimatorExchange exchange;
  exchange.setInitial(&a);
  CycleEngine e(config(), &exchange);
  e.setEstimator(exchange.inUse());
  // The motors never move: the start-up fit fails, and both jaws stay uncalibrated, never valid.
  std::uint8_t seq = 0;
  for (int k = 0; k < 60; ++k, ++seq) ASSERT_EQ(feed(e, seq, kT0Ns + k * kMs), CycleEvent::kComplete);
  ASSERT_EQ(a.sessionOffset()->state[0], est::SessionOffsetState::kFailed);
  // A hot reload must not open a second window (the jaw may grip by now): the new estimator takes the state.
  ASSERT_TRUE(exchange.offer(&b));
  EXPECT_EQ(e.onTick(kT0Ns + 60 * kMs), CycleEvent::kNone);
  ASSERT_EQ(e.estimator(), &b);
  EXPECT_EQ(b.sessionOffset()->state, a.sessionOffset()->state);
  ASSERT_EQ(feed(e, seq, kT0Ns + 61 * kMs), CycleEvent::kComplete);
  const drv::ForceEstimate fe = decode(e.outbox().frames[0]);
  EXPECT_TRUE(fe.flags & est::est_flags::kUncalibrated);
  EXPECT_FALSE(fe.flags & est::est_flags::kValid);
}

TEST(CycleEngine, overrunSetsFlagBit5OnTheNextCycleOnly) {
  CycleEngine e(config());
  FakeEstimator est;
  e.setEstimator(&est);
  ASSERT_EQ(feed(e, 1, kT0Ns), CycleEvent::kComplete);
  EXPECT_EQ(e.onSent(kT0Ns + kDeadlineNs + 1), SendVerdict::kOverrun);
  EXPECT_EQ(e.counters().overruns, 1u);
  EXPECT_EQ(decode(e.outbox().frames[0]).flags & drv::force_flags::kOverrun, 0);  // the late cycle itself
  ASSERT_EQ(feed(e, 2, kT0Ns + kMs), CycleEvent::kComplete);
  for (const auto& f : e.outbox().frames) {
    EXPECT_NE(decode(f).flags & drv::force_flags::kOverrun, 0);
    EXPECT_NE(decode(f).flags & drv::force_flags::kValid, 0);  // timing, not a bad estimate
  }
  EXPECT_EQ(e.onSent(kT0Ns + kMs + kDeadlineNs), SendVerdict::kInTime);  // at the deadline is in time
  ASSERT_EQ(feed(e, 3, kT0Ns + 2 * kMs), CycleEvent::kComplete);
  EXPECT_EQ(decode(e.outbox().frames[0]).flags & drv::force_flags::kOverrun, 0);
  // Without a send time (offline replay) nothing is an overrun.
  ASSERT_EQ(feed(e, 4, kT0Ns + 3 * kMs), CycleEvent::kComplete);
  ASSERT_EQ(feed(e, 5, kT0Ns + 4 * kMs), CycleEvent::kComplete);
  EXPECT_EQ(decode(e.outbox().frames[0]).flags & drv::force_flags::kOverrun, 0);
  EXPECT_EQ(e.counters().overruns, 1u);
  // A second onSent for the same emission counts nothing.
  EXPECT_EQ(e.onSent(kT0Ns + 10 * kMs), SendVerdict::kOverrun);
  EXPECT_EQ(e.onSent(kT0Ns + 10 * kMs), SendVerdict::kInTime);
  EXPECT_EQ(e.counters().overruns, 2u);
}

TEST(CycleEngine, overrunBurstWithinOneSecondIsReportedOnce) {
  daemon::DaemonConfig c = config();
  c.recorder.overrun_burst = 3;
  CycleEngine e(c);
  std::vector<SendVerdict> verdicts;
  for (std::uint8_t k = 0; k < 5; ++k) {
    const std::int64_t t = kT0Ns + k * kMs;
    ASSERT_EQ(feed(e, k, t), CycleEvent::kComplete);
    verdicts.push_back(e.onSent(t + 2 * kMs));
  }
  EXPECT_EQ(verdicts, (std::vector<SendVerdict>{SendVerdict::kOverrun, SendVerdict::kOverrun,
                                                SendVerdict::kOverrunBurst, SendVerdict::kOverrun,
                                                SendVerdict::kOverrun}));
  // A new one-second window starts counting again.
  for (std::uint8_t k = 5; k < 8; ++k) {
    const std::int64_t t = kT0Ns + 2000 * kMs + k * kMs;
    ASSERT_EQ(feed(e, k, t), CycleEvent::kComplete);
    verdicts.push_back(e.onSent(t + 2 * kMs));
  }
  EXPECT_EQ(verdicts.back(), SendVerdict::kOverrunBurst);
}

TEST(CycleEngine, rejectedFramesAreCountedAndOtherProtocolFramesIgnored) {
  CycleEngine e(config());
  drv::CanFrame rtr = motorFrame(0, 1);
  rtr.id |= CAN_RTR_FLAG;
  drv::CanFrame short_frame = motorFrame(1, 1);
  short_frame.len = 6;
  drv::CanFrame sensor;
  (void)e.codec().encodeSensor(drv::SensorForce{{1.0, 2.0}, 1}, sensor);
  EXPECT_EQ(e.onFrame(rtr, kT0Ns), CycleEvent::kNone);
  EXPECT_EQ(e.onFrame(short_frame, kT0Ns), CycleEvent::kNone);
  EXPECT_EQ(e.onFrame(sensor, kT0Ns), CycleEvent::kNone);
  EXPECT_EQ(e.counters().frames_rejected, 2u);
  EXPECT_EQ(e.assemblerCounters().frames, 0u);
  EXPECT_EQ(e.nextDeadlineNs(), daemon::rt::kNoDeadline);
}

TEST(CycleEngine, noEstimatorGivesDegradedFramesEveryCycle) {
  CycleEngine e(config());
  ASSERT_EQ(feed(e, 1, kT0Ns), CycleEvent::kComplete);
  const auto fe = decode(e.outbox().frames[0]);
  EXPECT_EQ(fe.flags & drv::force_flags::kValid, 0);
  EXPECT_NE(fe.flags & drv::force_flags::kDegraded, 0);
  EXPECT_EQ(fe.estimator, est::EstimatorKind::kNone);
}

TEST(CycleEngine, resetAssemblyDropsThePendingCycleAndTheSequenceReference) {
  CycleEngine e(config());
  ASSERT_EQ(feed(e, 200, kT0Ns), CycleEvent::kComplete);
  ASSERT_EQ(feed(e, 201, kT0Ns + kMs, 2), CycleEvent::kNone);
  e.resetAssembly();
  EXPECT_EQ(e.nextDeadlineNs(), daemon::rt::kNoDeadline);
  EXPECT_EQ(feed(e, 3, kT0Ns + 2 * kMs), CycleEvent::kComplete);  // an "older" sequence is accepted at once
  EXPECT_EQ(e.assemblerCounters().late, 0u);
}

TEST(CycleEngine, cyclesAllocateNothing) {
  EstimatorExchange exchange;
  FakeEstimator a(10.0), b(20.0);
  exchange.setInitial(&a);
  CycleEngine e(config(), &exchange);
  e.setEstimator(&a);
  std::uint64_t emitted = 0;
  auto sent = [&](CycleEvent ev, std::int64_t t) {
    if (ev == CycleEvent::kNone) return;
    ++emitted;
    (void)e.onSent(t + (emitted % 7 == 0 ? 2 * kMs : 50'000));
  };
  test::AllocationScope scope;
  for (int k = 0; k < 3000; ++k) {
    const std::int64_t t = kT0Ns + k * kMs;
    // Every third cycle misses a frame (stale, overtaken by the next one, or at its deadline when every sixth
    // also has a late tick); every 100th swaps the estimator.
    const std::size_t frames = k % 3 == 2 ? 3 : 4;
    if (k % 100 == 0) (void)exchange.offer(exchange.inUse() == &a ? &b : &a);
    for (std::size_t m = 0; m < frames; ++m) {
      const std::int64_t tm = t + static_cast<std::int64_t>(m) * 10'000;
      sent(e.onFrame(motorFrame(static_cast<std::uint8_t>(m), static_cast<std::uint8_t>(k)), tm), tm);
    }
    const std::int64_t tick = t + (k % 6 == 5 ? kDeadlineNs : 990'000);
    sent(e.onTick(tick), tick);
  }
  EXPECT_EQ(scope.count(), 0u) << "the engine allocated";
  EXPECT_EQ(emitted, e.counters().cycles);
  EXPECT_EQ(e.counters().complete, 2000u);
  EXPECT_EQ(e.counters().stale, 1000u);
  EXPECT_EQ(e.assemblerCounters().stale_deadline, 500u);
  EXPECT_EQ(e.assemblerCounters().stale_overtaken, 500u);
  EXPECT_EQ(e.counters().model_swaps, 30u);
  EXPECT_GT(e.counters().overruns, 0u);
}

namespace {
// Property test material. A genuine frame of cycle k says position (k·1000 + m·100) µrad and torque
// 2·((7k + m) mod 100) steps: an even number of steps, while a stray frame's torque is odd, so the estimator
// below can tell from its inputs alone whether they are one cycle's genuine frames.
constexpr double kPositionStep = 1e-6;  // the default protocol's scales
constexpr double kTorqueStep = 1e-5;

drv::MotorFeedback genuine(int k, std::uint8_t m) {
  return drv::MotorFeedback{m, (k * 1000.0 + m * 100.0) * kPositionStep,
                            2.0 * ((7 * k + m) % 100) * kTorqueStep, static_cast<std::uint8_t>(k),
                            drv::motor_status::kEnabled};
}

// Estimates nothing: checks that its input is cycle k's genuine frames, records k, answers f(k).
class WitnessEstimator final : public est::Estimator {
 public:
  static double forceOf(int k) { return (k % 1000) * 0.01; }
  est::EstimatorKind kind() const override { return est::EstimatorKind::kGp2; }
  void reset() override {}
  void step(const est::CycleInput& in, est::CycleOutput& out) noexcept override {
    const long k = std::lround(in.position_rad[0] / kPositionStep) / 1000;
    bool genuine_set = true;
    for (std::uint8_t m = 0; m < drv::kMotorCount; ++m) {
      const drv::MotorFeedback g = genuine(static_cast<int>(k), m);
      genuine_set &=
          std::lround(in.position_rad[m] / kPositionStep) == std::lround(g.position_rad / kPositionStep) &&
          std::lround(in.torque_nm[m] / kTorqueStep) == std::lround(g.torque_nm / kTorqueStep);
    }
    if (!genuine_set) ++mixed;
    cycles.push_back(genuine_set ? static_cast<int>(k) : -1);
    for (auto& j : out) j = est::JawEstimate{forceOf(static_cast<int>(k)), 0.1, est::est_flags::kValid};
  }
  est::JawFlags skip(double) noexcept override { return {}; }
  std::vector<int> cycles;  ///< per step: the genuine cycle estimated, −1 for a mixed input
  int mixed = 0;
};

struct Delivery {
  drv::MotorFeedback frame;
  std::int64_t t_ns;
};

struct Sent {
  CycleEvent event;
  drv::ForceEstimate left;
};

// Runs deliveries through the engine as the daemon's loop does (a tick after every frame, then until idle).
std::vector<Sent> run(CycleEngine& e, std::vector<Delivery> d) {
  std::stable_sort(d.begin(), d.end(), [](const Delivery& a, const Delivery& b) { return a.t_ns < b.t_ns; });
  std::vector<Sent> sent;
  auto keep = [&](CycleEvent ev) {
    if (ev != CycleEvent::kNone) sent.push_back({ev, decode(e.outbox().frames[0])});
    return ev != CycleEvent::kNone;
  };
  std::int64_t now = 0;
  for (const Delivery& x : d) {
    now = x.t_ns;
    drv::CanFrame f;
    (void)drv::Codec{}.encodeMotor(x.frame, f);
    (void)keep(e.onFrame(f, now));
    while (keep(e.onTick(now))) {
    }
  }
  for (int i = 0; i < 100 && e.nextDeadlineNs() != daemon::rt::kNoDeadline; ++i) {
    now = std::max(now, e.nextDeadlineNs());
    (void)keep(e.onTick(now));
  }
  return sent;
}

// Valid outputs: each the witness's genuine cycle, with its sequence and force, each cycle at most once and
// in order. Returns the cycles answered valid.
std::vector<int> checkValidOutputs(const std::vector<Sent>& sent, const WitnessEstimator& w) {
  std::vector<int> valid;
  std::size_t step = 0;
  for (const Sent& s : sent) {
    if (s.event != CycleEvent::kComplete) {
      EXPECT_EQ(s.left.flags & drv::force_flags::kValid, 0) << "a cycle not estimated was sent valid";
      continue;
    }
    const int k = w.cycles.at(step++);
    if ((s.left.flags & drv::force_flags::kValid) == 0) continue;
    EXPECT_GE(k, 0) << "a valid force from a mixed input";
    EXPECT_EQ(s.left.sequence, static_cast<std::uint8_t>(k));
    EXPECT_NEAR(s.left.force_n, WitnessEstimator::forceOf(k), 1e-3);
    if (!valid.empty()) {
      EXPECT_GT(k, valid.back()) << "answered twice or out of order";
    }
    valid.push_back(k);
  }
  return valid;
}
}  // namespace

TEST(CycleEngine, everyValidForceIsOneGenuineCycleUnderRandomFaults) {
  std::mt19937 rng(20261216);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int trial = 0; trial < 5; ++trial) {
    constexpr int kCycles = 3000;  // wraps the sequence 11 times
    // Each frame's fate first, so strays can spare the cycles that lose a frame: a stray standing in for a
    // lost frame is indistinguishable from the drive's (CAN has no authentication; docs/reliability.md).
    enum Fate : std::uint8_t { kOnTime, kLost, kLate, kRepeated };
    std::vector<std::array<Fate, drv::kMotorCount>> fate(kCycles);
    std::vector<bool> impaired(kCycles, false);
    for (int k = 0; k < kCycles; ++k) {
      const bool lossy = u(rng) < 0.05;
      for (auto& f : fate[k]) {
        const double r = u(rng);
        f = lossy && r < 0.5 ? kLost : r < 0.03 ? kLate : r < 0.06 ? kRepeated : kOnTime;
        impaired[k] = impaired[k] || f == kLost || f == kLate;
      }
    }
    std::vector<Delivery> d;
    std::vector<std::array<std::int64_t, drv::kMotorCount>> at(kCycles);  // genuine frames' arrival times
    for (int k = 0; k < kCycles; ++k) {
      for (std::uint8_t m = 0; m < drv::kMotorCount; ++m) {
        const drv::MotorFeedback g = genuine(k, m);
        const std::int64_t tf = kT0Ns + k * kMs + m * 50'000 + static_cast<std::int64_t>(u(rng) * 300'000);
        at[k][m] =
            fate[k][m] == kLate ? tf + 2 * kMs : tf;  // late: after its cycle's deadline; else reordered
        if (fate[k][m] == kLost) continue;
        d.push_back({g, at[k][m]});
        if (fate[k][m] == kRepeated) d.push_back({g, tf + 100'000});
      }
    }
    for (int k = 0; k < kCycles; ++k) {
      const double r = u(rng);
      auto stray = [&](int target, std::uint8_t m) {
        drv::MotorFeedback s = genuine(target, m);
        s.torque_nm = (2.0 * static_cast<double>(rng() % 1000) + 1.0 - 1000.0) * kTorqueStep;  // odd: stray
        s.position_rad = static_cast<double>(rng() % 1000000) * kPositionStep;
        return s;
      };
      const int target = k + static_cast<int>(rng() % 4);
      const auto m = static_cast<std::uint8_t>(rng() % drv::kMotorCount);
      if (r < 0.02 && target < kCycles && !impaired[target]) {
        // Conflicting: before its motor's genuine frame, unless that is the cycle's last (then the stray
        // would complete the cycle first and stand in for it, undetectably); or after it.
        const auto& t = at[target];
        const bool last = at[target][m] == *std::max_element(t.begin(), t.end());
        d.push_back({stray(target, m), at[target][m] + (last || u(rng) < 0.5 ? 5'000 : -5'000)});
      }
      if (r > 0.98)
        d.push_back({stray(k + 40 + static_cast<int>(rng() % 60), m), kT0Ns + k * kMs});  // far off
    }
    CycleEngine e(config());
    WitnessEstimator w;
    e.setEstimator(&w);
    const std::vector<Sent> sent = run(e, d);
    EXPECT_EQ(w.mixed, 0) << "trial " << trial;
    const std::vector<int> valid = checkValidOutputs(sent, w);
    // Most cycles still get through: lossy ones and those hit by a stray or late frame do not.
    EXPECT_GT(valid.size(), static_cast<std::size_t>(kCycles * 0.8)) << "trial " << trial;
    EXPECT_GT(e.assemblerCounters().conflicts, 0u);
    EXPECT_GT(e.assemblerCounters().out_of_window, 0u);
    EXPECT_GT(e.assemblerCounters().duplicates, 0u);
    EXPECT_EQ(e.assemblerCounters().resyncs_evidence, 0u);
  }
}

TEST(CycleEngine, oneBadFrameCostsAtMostOneCycle) {
  enum Fault { kLost, kLate, kRepeated, kStrayInWindow, kStrayFarAhead, kStrayFarBehind, kReordered, kCount };
  std::mt19937 rng(7);
  for (int fault = 0; fault < kCount; ++fault) {
    for (int trial = 0; trial < 40; ++trial) {
      constexpr int kCycles = 60;
      const int k0 = 250 + static_cast<int>(rng() % 20);  // around the wrap of the sequence
      const int hit = k0 + 10 + static_cast<int>(rng() % 40);
      const auto hit_motor = static_cast<std::uint8_t>(rng() % drv::kMotorCount);
      std::vector<Delivery> d;
      for (int k = k0; k < k0 + kCycles; ++k) {
        const std::int64_t t = kT0Ns + (k - k0) * kMs;
        for (std::uint8_t m = 0; m < drv::kMotorCount; ++m) {
          const drv::MotorFeedback g = genuine(k, m);
          const bool here = k == hit && m == hit_motor;
          const std::int64_t tf = t + m * 50'000;
          if (here && fault == kLost) continue;
          if (here && fault == kLate) {
            d.push_back({g, tf + 2 * kMs});
            continue;
          }
          if (here && fault == kReordered) {
            d.push_back({g, t + kMs + 120'000});  // after the next cycle's first frames
            continue;
          }
          d.push_back({g, tf});
          if (here && fault == kRepeated) d.push_back({g, tf + 10'000});
          if (here && fault >= kStrayInWindow && fault <= kStrayFarBehind) {
            const int target = fault == kStrayInWindow   ? k + static_cast<int>(rng() % 4)
                               : fault == kStrayFarAhead ? k + 5 + static_cast<int>(rng() % 120)
                                                         : k - 1 - static_cast<int>(rng() % 120);
            const auto sm = static_cast<std::uint8_t>(rng() % drv::kMotorCount);
            drv::MotorFeedback s = genuine(target, sm);
            s.torque_nm += kTorqueStep;  // odd: a stray
            // Just after its motor's genuine frame (just before it, and the cycle's last, it would stand in
            // for it undetectably: the random test above covers the other orders).
            d.push_back({s, kT0Ns + (target - k0) * kMs + sm * 50'000 + 5'000});
          }
        }
      }
      CycleEngine e(config());
      WitnessEstimator w;
      e.setEstimator(&w);
      const std::vector<int> valid = checkValidOutputs(run(e, d), w);
      EXPECT_EQ(w.mixed, 0);
      EXPECT_GE(valid.size() + 1, static_cast<std::size_t>(kCycles))
          << "fault " << fault << " at cycle " << hit << " motor " << int(hit_motor) << " cost "
          << kCycles - static_cast<int>(valid.size()) << " cycles";
    }
  }
}
