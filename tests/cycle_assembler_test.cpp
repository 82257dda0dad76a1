// SPDX-License-Identifier: MIT
#include "daemon/cycle_assembler.hpp"

#include <gtest/gtest.h>

#include <vector>

#include "support/alloc_counter.hpp"

using gripforce::daemon::rt::CycleAssembler;
using gripforce::daemon::rt::CycleEvent;
using gripforce::daemon::rt::kNoDeadline;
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
MotorFeedback stray(std::uint8_t motor, std::uint8_t seq) {
  MotorFeedback f = frame(motor, seq);
  f.torque_nm = 0.25;  // what one stray frame on a drive's ID would say instead
  return f;
}

struct Emitted {
  CycleEvent event;
  MotorCycle cycle;
};

// Drives the assembler as the engine does: deadlines first, then the frame, then every cycle that is done.
class Feeder {
 public:
  Feeder() : a(kDeadline, kResync) {}
  std::vector<Emitted> offer(const MotorFeedback& f, std::int64_t t) {
    a.expire(t);
    a.add(f, t, t / 1000);
    return drain();
  }
  std::vector<Emitted> cycle(std::uint8_t seq, std::int64_t t) {
    std::vector<Emitted> all;
    for (std::uint8_t m = 0; m < 4; ++m) {
      for (const Emitted& e : offer(frame(m, seq), t + m)) all.push_back(e);
    }
    return all;
  }
  std::vector<Emitted> tick(std::int64_t t) {
    a.expire(t);
    return drain();
  }
  CycleAssembler a;

 private:
  std::vector<Emitted> drain() {
    std::vector<Emitted> out;
    MotorCycle c;
    for (CycleEvent e = a.pop(c); e != CycleEvent::kNone; e = a.pop(c)) out.push_back({e, c});
    return out;
  }
};

::testing::AssertionResult isOne(const std::vector<Emitted>& got, CycleEvent event, std::uint8_t seq) {
  if (got.size() != 1) return ::testing::AssertionFailure() << got.size() << " cycles emitted, not 1";
  if (got[0].event != event || got[0].cycle.sequence != seq)
    return ::testing::AssertionFailure()
           << "cycle " << int(got[0].cycle.sequence) << " event " << int(got[0].event);
  return ::testing::AssertionSuccess();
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
  Feeder f;
  EXPECT_TRUE(f.offer(frame(0, 5), 0).empty());
  EXPECT_TRUE(f.offer(frame(2, 5), 10).empty());
  EXPECT_TRUE(f.offer(frame(1, 5), 20).empty());
  const auto got = f.offer(frame(3, 5), 30'000);
  ASSERT_TRUE(isOne(got, CycleEvent::kComplete, 5));
  const MotorCycle& c = got[0].cycle;
  EXPECT_TRUE(c.complete());
  EXPECT_EQ(c.conflict_mask, 0);
  EXPECT_EQ(c.first_frame_ns, 0);
  EXPECT_EQ(c.last_frame_ns, 30'000);
  EXPECT_EQ(c.last_frame_kernel_us, 30);
  EXPECT_DOUBLE_EQ(c.motor[2].position_rad, frame(2, 5).position_rad);
  EXPECT_EQ(f.a.counters().complete, 1u);
  EXPECT_EQ(f.a.nextDeadlineNs(), kNoDeadline);
}

TEST(CycleAssembler, incompleteCycleGoesStaleAtItsDeadline) {
  Feeder f;
  (void)f.offer(frame(0, 9), 1000);
  (void)f.offer(frame(1, 9), 1100);
  EXPECT_EQ(f.a.nextDeadlineNs(), 1000 + kDeadline);
  EXPECT_TRUE(f.tick(1000 + kDeadline - 1).empty());
  const auto got = f.tick(1000 + kDeadline);
  ASSERT_TRUE(isOne(got, CycleEvent::kStale, 9));
  EXPECT_EQ(got[0].cycle.received_mask, 0b0011);
  EXPECT_EQ(f.a.counters().stale_deadline, 1u);
  // Its missing frames arriving late never produce a second output.
  EXPECT_TRUE(f.offer(frame(2, 9), 1000 + 2 * kDeadline).empty());
  EXPECT_TRUE(f.offer(frame(3, 9), 1000 + 2 * kDeadline).empty());
  EXPECT_EQ(f.a.counters().late, 2u);
  EXPECT_EQ(f.a.counters().complete, 0u);
}

TEST(CycleAssembler, frameAfterItsCyclesDeadlineCannotCompleteIt) {
  Feeder f;
  for (std::uint8_t m = 0; m < 3; ++m) (void)f.offer(frame(m, 4), 0);
  ASSERT_TRUE(isOne(f.offer(frame(3, 4), kDeadline), CycleEvent::kStale, 4));
  EXPECT_EQ(f.a.counters().late, 1u);
}

TEST(CycleAssembler, earlyFrameOfTheNextCycleDoesNotCostTheCycleInHand) {
  Feeder f;
  (void)f.offer(frame(0, 1), 0);
  (void)f.offer(frame(1, 1), 10);
  EXPECT_TRUE(f.offer(frame(0, 2), 20).empty());  // cycle 2 begins before cycle 1 is whole
  (void)f.offer(frame(2, 1), 30);
  ASSERT_TRUE(isOne(f.offer(frame(3, 1), 40), CycleEvent::kComplete, 1));
  for (std::uint8_t m = 1; m < 3; ++m) EXPECT_TRUE(f.offer(frame(m, 2), kMs).empty());
  ASSERT_TRUE(isOne(f.offer(frame(3, 2), kMs), CycleEvent::kComplete, 2));
  EXPECT_EQ(f.a.counters().stale_overtaken + f.a.counters().stale_deadline, 0u);
}

TEST(CycleAssembler, newerCompleteCycleOvertakesAnIncompleteOneAndBothLeaveInOrder) {
  Feeder f;
  for (std::uint8_t m = 0; m < 3; ++m) (void)f.offer(frame(m, 1), 0);  // motor 3 of cycle 1 is lost
  for (std::uint8_t m = 0; m < 3; ++m) EXPECT_TRUE(f.offer(frame(m, 2), 100).empty());
  const auto got = f.offer(frame(3, 2), 200);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0].event, CycleEvent::kStale);
  EXPECT_EQ(got[0].cycle.sequence, 1);
  EXPECT_EQ(got[1].event, CycleEvent::kComplete);
  EXPECT_EQ(got[1].cycle.sequence, 2);
  EXPECT_EQ(got[1].cycle.skipped_before, 0);
  EXPECT_EQ(f.a.counters().stale_overtaken, 1u);
}

TEST(CycleAssembler, identicalRepeatIsADuplicateNotAConflict) {
  Feeder f;
  (void)f.offer(frame(0, 3), 0);
  EXPECT_TRUE(f.offer(frame(0, 3), 1).empty());
  EXPECT_EQ(f.a.counters().duplicates, 1u);
  (void)f.offer(frame(1, 3), 2);
  (void)f.offer(frame(2, 3), 3);
  ASSERT_TRUE(isOne(f.offer(frame(3, 3), 4), CycleEvent::kComplete, 3));
  // A whole repeated cycle after it was emitted is late, not a second cycle.
  EXPECT_TRUE(f.cycle(3, 10).empty());
  EXPECT_EQ(f.a.counters().late, 4u);
  EXPECT_EQ(f.a.counters().complete, 1u);
}

TEST(CycleAssembler, conflictingFrameMakesTheCycleInconsistentWhicheverCameFirst) {
  for (const bool stray_first : {true, false}) {
    Feeder f;
    if (stray_first) (void)f.offer(stray(2, 7), 0);
    (void)f.offer(frame(0, 7), 10);
    (void)f.offer(frame(1, 7), 20);
    (void)f.offer(frame(2, 7), 30);
    if (!stray_first) (void)f.offer(stray(2, 7), 40);
    const auto got = f.offer(frame(3, 7), 50);
    ASSERT_TRUE(isOne(got, CycleEvent::kInconsistent, 7)) << "stray first: " << stray_first;
    EXPECT_EQ(got[0].cycle.conflict_mask, 0b0100);
    EXPECT_EQ(f.a.counters().conflicts, 1u);
    EXPECT_EQ(f.a.counters().inconsistent, 1u);
    EXPECT_EQ(f.a.counters().complete, 0u);
    // The next cycle is unaffected.
    ASSERT_TRUE(isOne(f.cycle(8, kMs), CycleEvent::kComplete, 8));
  }
}

TEST(CycleAssembler, strayFrameAfterItsCycleLeftIsLateAndHarmless) {
  Feeder f;
  ASSERT_TRUE(isOne(f.cycle(7, 0), CycleEvent::kComplete, 7));
  EXPECT_TRUE(f.offer(stray(2, 7), 100).empty());
  EXPECT_EQ(f.a.counters().late, 1u);
  ASSERT_TRUE(isOne(f.cycle(8, kMs), CycleEvent::kComplete, 8));
}

TEST(CycleAssembler, framesReorderedWithinACycleStillComplete) {
  Feeder f;
  for (std::uint8_t m : {3, 1, 0}) EXPECT_TRUE(f.offer(frame(m, 7), 0).empty());
  EXPECT_TRUE(isOne(f.offer(frame(2, 7), 0), CycleEvent::kComplete, 7));
}

TEST(CycleAssembler, frameOfAnOlderCycleIsLate) {
  Feeder f;
  ASSERT_TRUE(isOne(f.cycle(10, 0), CycleEvent::kComplete, 10));
  EXPECT_TRUE(f.offer(frame(1, 9), 2).empty());
  EXPECT_TRUE(f.offer(frame(1, 10), 2).empty());
  EXPECT_EQ(f.a.counters().late, 2u);
}

TEST(CycleAssembler, sequenceWrapsFrom255To0) {
  Feeder f;
  for (int i = 0; i < 600; ++i)
    ASSERT_TRUE(isOne(f.cycle(static_cast<std::uint8_t>(i), i * kMs), CycleEvent::kComplete,
                      static_cast<std::uint8_t>(i)))
        << i;
  EXPECT_EQ(f.a.counters().complete, 600u);
  EXPECT_EQ(f.a.counters().late, 0u);
  EXPECT_EQ(f.a.counters().missed_cycles, 0u);
}

TEST(CycleAssembler, missingWholeCyclesWithinTheWindowAreCountedAndReported) {
  Feeder f;
  ASSERT_TRUE(isOne(f.cycle(254, 0), CycleEvent::kComplete, 254));
  const auto got = f.cycle(1, 3 * kMs);  // 255 and 0 never arrived
  ASSERT_TRUE(isOne(got, CycleEvent::kComplete, 1));
  EXPECT_EQ(got[0].cycle.skipped_before, 2);
  EXPECT_EQ(f.a.counters().missed_cycles, 2u);
}

TEST(CycleAssembler, oneStrayFrameFarAheadIsDroppedAndOutputGoesOn) {
  Feeder f;
  ASSERT_TRUE(isOne(f.cycle(10, 0), CycleEvent::kComplete, 10));
  EXPECT_TRUE(f.offer(stray(0, 110), kMs / 2).empty());
  EXPECT_EQ(f.a.counters().out_of_window, 1u);
  for (int i = 11; i < 120; ++i)
    ASSERT_TRUE(isOne(f.cycle(static_cast<std::uint8_t>(i), (i - 10) * kMs), CycleEvent::kComplete,
                      static_cast<std::uint8_t>(i)))
        << i;
  EXPECT_EQ(f.a.counters().late, 0u);
  EXPECT_EQ(f.a.counters().resyncs_evidence, 0u);
}

TEST(CycleAssembler, cyclesLostBeyondTheWindowResynchroniseOnTheFirstCompleteCycle) {
  Feeder f;
  ASSERT_TRUE(isOne(f.cycle(250, 0), CycleEvent::kComplete, 250));
  const auto got = f.cycle(2, 8 * kMs);  // 251..1 never arrived: 7 cycles, more than the window
  ASSERT_TRUE(isOne(got, CycleEvent::kComplete, 2));
  EXPECT_EQ(got[0].cycle.skipped_before, 7);
  EXPECT_EQ(f.a.counters().missed_cycles, 7u);
  EXPECT_EQ(f.a.counters().resyncs_evidence, 1u);
  ASSERT_TRUE(isOne(f.cycle(3, 9 * kMs), CycleEvent::kComplete, 3));
}

TEST(CycleAssembler, drivesRestartingAtAnOlderSequenceAreFollowedWithinOneCycle) {
  Feeder f;
  ASSERT_TRUE(isOne(f.cycle(100, 0), CycleEvent::kComplete, 100));
  (void)f.offer(frame(0, 101), kMs);  // cycle 101 is cut short by the restart
  const auto got = f.cycle(0, 2 * kMs);
  ASSERT_TRUE(isOne(got, CycleEvent::kComplete, 0));
  EXPECT_EQ(got[0].cycle.skipped_before, 0);
  EXPECT_EQ(f.a.counters().abandoned, 1u);
  ASSERT_TRUE(isOne(f.cycle(1, 3 * kMs), CycleEvent::kComplete, 1));
}

TEST(CycleAssembler, inconsistentOutOfWindowFramesAreNoEvidence) {
  Feeder f;
  ASSERT_TRUE(isOne(f.cycle(100, 0), CycleEvent::kComplete, 100));
  (void)f.offer(stray(1, 0), kMs);
  EXPECT_TRUE(f.cycle(0, kMs).empty());  // motor 1 conflicts: not a cycle to follow
  EXPECT_EQ(f.a.counters().resyncs_evidence, 0u);
  ASSERT_TRUE(isOne(f.cycle(101, 2 * kMs), CycleEvent::kComplete, 101));
}

TEST(CycleAssembler, strayFirstFrameIsCorrectedByTheDrivesFirstCycle) {
  Feeder f;
  (void)f.offer(stray(0, 200), 0);  // sets the reference: the drives' sequence 5 is out of its window
  const auto got = f.cycle(5, kMs);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].event, CycleEvent::kComplete);
  EXPECT_EQ(got[0].cycle.sequence, 5);
  EXPECT_EQ(f.a.counters().abandoned, 1u);
  ASSERT_TRUE(isOne(f.cycle(6, 2 * kMs), CycleEvent::kComplete, 6));
}

TEST(CycleAssembler, longSilenceResynchronisesToAnySequence) {
  Feeder f;
  ASSERT_TRUE(isOne(f.cycle(100, 0), CycleEvent::kComplete, 100));
  // Drives restarted and count from 90: "older" than 100, but after the silence it is accepted at once.
  ASSERT_TRUE(isOne(f.cycle(90, kResync + kMs), CycleEvent::kComplete, 90));
  EXPECT_EQ(f.a.counters().resyncs, 1u);
  EXPECT_EQ(f.a.counters().late, 0u);
}

TEST(CycleAssembler, addExpireAndPopDoNotAllocate) {
  CycleAssembler a(kDeadline, kResync);
  MotorCycle out;
  gripforce::test::AllocationScope scope;
  for (int i = 0; i < 1000; ++i) {
    for (std::uint8_t m = 0; m < 4; ++m) {
      a.expire(i * kMs);
      a.add(frame(m, static_cast<std::uint8_t>(i % 7 == 0 ? i + 60 : i)), i * kMs, 0);
      while (a.pop(out) != CycleEvent::kNone) {
      }
    }
  }
  EXPECT_EQ(scope.count(), 0u);
}
