// SPDX-License-Identifier: MIT
#include "daemon/cycle_assembler.hpp"

#include <gtest/gtest.h>

#include "support/alloc_counter.hpp"

using gripforce::daemon::rt::CycleAssembler;
using gripforce::daemon::rt::CycleEvent;
using gripforce::daemon::rt::MotorCycle;
using gripforce::daemon::rt::sequenceDelta;
using gripforce::drv::MotorFeedback;

namespace {
constexpr std::int64_t kMs = 1'000'000;
constexpr std::int64_t kDeadline = 1'500'000;  // 1.5 periods of 1 ms
constexpr std::int64_t kResync = 100 * kMs;

MotorFeedback frame(std::uint8_t motor, std::uint8_t seq) {
  return MotorFeedback{motor, 0.1 * motor + seq * 1e-3, 0.01 * motor, seq, 1};
}

// Feeds the 4 frames of `seq` at time t; returns the last event.
CycleEvent feedCycle(CycleAssembler& a, std::uint8_t seq, std::int64_t t, MotorCycle& out) {
  CycleEvent e = CycleEvent::kNone;
  for (std::uint8_t m = 0; m < 4; ++m) {
    const CycleEvent ev = a.add(frame(m, seq), t, 1000, out);
    if (ev != CycleEvent::kNone) e = ev;
  }
  return e;
}
}  // namespace

TEST(CycleAssembler, sequenceDeltaWrapsAt256) {
  EXPECT_EQ(sequenceDelta(0, 255), 1);
  EXPECT_EQ(sequenceDelta(255, 0), -1);
  EXPECT_EQ(sequenceDelta(10, 10), 0);
  EXPECT_EQ(sequenceDelta(127, 0), 127);
  EXPECT_EQ(sequenceDelta(128, 0), -128);
}

TEST(CycleAssembler, completeCycleIsEmittedOnItsLastFrame) {
  CycleAssembler a(kDeadline, kResync);
  MotorCycle out;
  EXPECT_EQ(a.add(frame(0, 5), 0, 1, out), CycleEvent::kNone);
  EXPECT_EQ(a.add(frame(2, 5), 10, 2, out), CycleEvent::kNone);
  EXPECT_EQ(a.add(frame(1, 5), 20, 3, out), CycleEvent::kNone);
  ASSERT_EQ(a.add(frame(3, 5), 30, 4, out), CycleEvent::kComplete);
  EXPECT_EQ(out.sequence, 5);
  EXPECT_TRUE(out.complete());
  EXPECT_EQ(out.first_frame_ns, 0);
  EXPECT_EQ(out.last_frame_ns, 30);
  EXPECT_EQ(out.last_frame_kernel_us, 4);
  EXPECT_DOUBLE_EQ(out.motor[2].position_rad, frame(2, 5).position_rad);
  EXPECT_EQ(a.counters().complete, 1u);
  EXPECT_EQ(a.nextDeadlineNs(), gripforce::daemon::rt::kNoDeadline);
}

TEST(CycleAssembler, incompleteCycleGoesStaleAtItsDeadline) {
  CycleAssembler a(kDeadline, kResync);
  MotorCycle out;
  (void)a.add(frame(0, 9), 1000, 1, out);
  (void)a.add(frame(1, 9), 1100, 1, out);
  EXPECT_EQ(a.nextDeadlineNs(), 1000 + kDeadline);
  EXPECT_EQ(a.poll(1000 + kDeadline - 1, out), CycleEvent::kNone);
  ASSERT_EQ(a.poll(1000 + kDeadline, out), CycleEvent::kStale);
  EXPECT_EQ(out.sequence, 9);
  EXPECT_EQ(out.received_mask, 0b0011);
  EXPECT_EQ(a.counters().stale_deadline, 1u);
  // Its missing frames arriving late never produce a second output.
  EXPECT_EQ(a.add(frame(2, 9), 1000 + 2 * kDeadline, 1, out), CycleEvent::kNone);
  EXPECT_EQ(a.add(frame(3, 9), 1000 + 2 * kDeadline, 1, out), CycleEvent::kNone);
  EXPECT_EQ(a.counters().late, 2u);
  EXPECT_EQ(a.counters().complete, 0u);
}

TEST(CycleAssembler, newerSequenceOvertakesAnIncompleteCycle) {
  CycleAssembler a(kDeadline, kResync);
  MotorCycle out;
  (void)a.add(frame(0, 1), 0, 1, out);
  (void)a.add(frame(1, 1), 0, 1, out);
  ASSERT_EQ(a.add(frame(0, 2), 100, 1, out), CycleEvent::kStale);
  EXPECT_EQ(out.sequence, 1);
  EXPECT_EQ(a.counters().stale_overtaken, 1u);
  (void)a.add(frame(1, 2), 110, 1, out);
  (void)a.add(frame(2, 2), 120, 1, out);
  ASSERT_EQ(a.add(frame(3, 2), 130, 1, out), CycleEvent::kComplete);
  EXPECT_EQ(out.sequence, 2);
  EXPECT_EQ(out.skipped_before, 0);
}

TEST(CycleAssembler, duplicateFrameIsDroppedAndTheFirstKept) {
  CycleAssembler a(kDeadline, kResync);
  MotorCycle out;
  (void)a.add(frame(0, 3), 0, 1, out);
  MotorFeedback dup = frame(0, 3);
  dup.position_rad = 99.0;
  EXPECT_EQ(a.add(dup, 1, 1, out), CycleEvent::kNone);
  EXPECT_EQ(a.counters().duplicates, 1u);
  (void)a.add(frame(1, 3), 2, 1, out);
  (void)a.add(frame(2, 3), 3, 1, out);
  ASSERT_EQ(a.add(frame(3, 3), 4, 1, out), CycleEvent::kComplete);
  EXPECT_DOUBLE_EQ(out.motor[0].position_rad, frame(0, 3).position_rad);
  // A whole repeated cycle after it was emitted is late, not a second cycle.
  EXPECT_EQ(feedCycle(a, 3, 10, out), CycleEvent::kNone);
  EXPECT_EQ(a.counters().late, 4u);
  EXPECT_EQ(a.counters().complete, 1u);
}

TEST(CycleAssembler, framesReorderedWithinACycleStillComplete) {
  CycleAssembler a(kDeadline, kResync);
  MotorCycle out;
  for (std::uint8_t m : {3, 1, 0}) EXPECT_EQ(a.add(frame(m, 7), 0, 1, out), CycleEvent::kNone);
  EXPECT_EQ(a.add(frame(2, 7), 0, 1, out), CycleEvent::kComplete);
}

TEST(CycleAssembler, frameOfAnOlderCycleAfterANewerOneStartedIsLate) {
  CycleAssembler a(kDeadline, kResync);
  MotorCycle out;
  ASSERT_EQ(feedCycle(a, 10, 0, out), CycleEvent::kComplete);
  (void)a.add(frame(0, 12), 1, 1, out);
  EXPECT_EQ(a.add(frame(1, 11), 2, 1, out), CycleEvent::kNone);
  EXPECT_EQ(a.counters().late, 1u);
}

TEST(CycleAssembler, sequenceWrapsFrom255To0) {
  CycleAssembler a(kDeadline, kResync);
  MotorCycle out;
  for (int i = 0; i < 600; ++i) {
    ASSERT_EQ(feedCycle(a, static_cast<std::uint8_t>(i), i * kMs, out), CycleEvent::kComplete) << i;
    EXPECT_EQ(out.sequence, static_cast<std::uint8_t>(i));
  }
  EXPECT_EQ(a.counters().complete, 600u);
  EXPECT_EQ(a.counters().late, 0u);
  EXPECT_EQ(a.counters().missed_cycles, 0u);
}

TEST(CycleAssembler, missingWholeCyclesAreCountedAndReported) {
  CycleAssembler a(kDeadline, kResync);
  MotorCycle out;
  ASSERT_EQ(feedCycle(a, 250, 0, out), CycleEvent::kComplete);
  ASSERT_EQ(feedCycle(a, 2, 8 * kMs, out), CycleEvent::kComplete);  // 251..1 never arrived: 6 cycles
  EXPECT_EQ(out.skipped_before, 7);
  EXPECT_EQ(a.counters().missed_cycles, 7u);
}

TEST(CycleAssembler, longSilenceResynchronisesToAnySequence) {
  CycleAssembler a(kDeadline, kResync);
  MotorCycle out;
  ASSERT_EQ(feedCycle(a, 100, 0, out), CycleEvent::kComplete);
  // Drives restarted and count from 0 again: 0 is "older" than 100, but after the silence it is accepted.
  ASSERT_EQ(feedCycle(a, 0, kResync + kMs, out), CycleEvent::kComplete);
  EXPECT_EQ(a.counters().resyncs, 1u);
  EXPECT_EQ(a.counters().late, 0u);
}

TEST(CycleAssembler, addAndPollDoNotAllocate) {
  CycleAssembler a(kDeadline, kResync);
  MotorCycle out;
  gripforce::test::AllocationScope scope;
  for (int i = 0; i < 1000; ++i) {
    (void)feedCycle(a, static_cast<std::uint8_t>(i), i * kMs, out);
    (void)a.poll(i * kMs, out);
  }
  EXPECT_EQ(scope.count(), 0u);
}
