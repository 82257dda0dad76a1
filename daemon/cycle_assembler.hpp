// SPDX-License-Identifier: MIT
#pragma once
// Groups motor frames into control cycles by sequence number (real-time path: no allocation, no system
// calls).
//
// Up to kSlots consecutive cycles are assembled at once, in a ring indexed by sequence number, so a frame of
// the next cycle arriving early, frames reordered across cycles, or one stray frame do not cost the cycle in
// hand. A cycle is done when it is
// clang-format off
//   - complete:     each of the kMotorCount motors sent a frame (an identical repeat is a harmless duplicate);
//   - inconsistent: all motors sent, but one sent two different frames: which is the drive's is unknown, so the
//                   cycle is never estimated (a stray frame with the right ID and sequence would otherwise be
//                   taken for the drive's, or the drive's for it);
//   - stale:        still incomplete deadline_ns after its first frame, or overtaken: a newer cycle was done by
//                   all its frames first.
// clang-format on
// Done cycles leave in sequence order, one per pop(). Sequence numbers wrap at 256 and are compared as signed
// 8-bit differences against the last cycle popped (the base): a frame up to kLateWindow cycles behind it is
// late and dropped, so it can never produce a second or a wrong output. A frame further behind, or more than
// kSlots ahead, is out of window and dropped too, since one frame is no evidence; but a complete, consistent
// cycle of out-of-window frames is, and the assembler resynchronises to it (the drives restarted, or more
// than kSlots cycles were lost).
// After resync_ns without a popped cycle and with nothing pending, any sequence number is accepted again.
#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>

#include "drivers/protocol.hpp"

namespace gripforce::daemon::rt {

inline constexpr std::int64_t kNoDeadline = std::numeric_limits<std::int64_t>::max();
inline constexpr std::uint8_t kAllMotors = (1u << drv::kMotorCount) - 1;
static_assert(drv::kMotorCount <= 8, "received_mask is 8 bits");

struct MotorCycle {
  std::uint8_t sequence = 0;       ///< the cycle's sequence number
  std::uint8_t received_mask = 0;  ///< bit i set: motor i's frame arrived
  std::uint8_t conflict_mask = 0;  ///< bit i set: motor i sent two different frames
  std::array<drv::MotorFeedback, drv::kMotorCount>
      motor{};                      ///< the first frame of each motor in received_mask
  std::int64_t first_frame_ns = 0;  ///< monotonic time the first frame was read [ns]
  std::int64_t last_frame_ns = 0;   ///< monotonic time the latest frame was read [ns]
  std::int64_t last_frame_kernel_us =
      0;                            ///< kernel receive timestamp of the latest frame [µs, CLOCK_REALTIME]
  std::uint8_t skipped_before = 0;  ///< whole cycles missing between the previous popped cycle and this one

  [[nodiscard]] bool complete() const { return received_mask == kAllMotors; }
  /// The drives' status bytes, as drv::jawInputsReady takes them.
  [[nodiscard]] std::array<std::uint8_t, drv::kMotorCount> status() const;
};

/// Why a cycle left the assembler. Everything but kComplete is never estimated.
enum class CycleEvent : std::uint8_t { kNone, kComplete, kStale, kInconsistent };

struct AssemblerCounters {
  std::uint64_t frames = 0;           ///< motor frames offered
  std::uint64_t complete = 0;         ///< cycles popped complete
  std::uint64_t inconsistent = 0;     ///< cycles popped inconsistent (a motor sent two different frames)
  std::uint64_t stale_deadline = 0;   ///< cycles popped stale: incomplete at the deadline
  std::uint64_t stale_overtaken = 0;  ///< cycles popped stale: a newer cycle was done first
  std::uint64_t duplicates = 0;       ///< identical repeats of a motor's frame within one cycle (dropped)
  std::uint64_t conflicts = 0;        ///< frames differing from their motor's earlier frame of the cycle
  std::uint64_t late = 0;             ///< frames of cycles done, popped, or up to kLateWindow older (dropped)
  std::uint64_t out_of_window =
      0;  ///< frames further behind or more than kSlots ahead (dropped unless they resync)
  std::uint64_t missed_cycles = 0;     ///< sequence numbers never seen at all
  std::uint64_t resyncs = 0;           ///< sequence tracking restarted after a silence
  std::uint64_t resyncs_evidence = 0;  ///< sequence tracking moved to a complete out-of-window cycle
  std::uint64_t abandoned = 0;         ///< pending cycles dropped by an evidence resync (never popped)
};

class CycleAssembler {
 public:
  /// Cycles assembled at once: the window of sequence numbers ahead of the base that are accepted. At 1 kHz
  /// with a deadline of 1.5 periods about two are open; a stray frame lands in the window with odds
  /// kSlots / 256.
  static constexpr std::size_t kSlots = 4;
  static_assert((kSlots & (kSlots - 1)) == 0 && kSlots < 128, "a power of two, well inside the 8-bit window");
  /// Frames up to this many cycles behind the base are late, not evidence of a restart: 32 ms at 1 kHz is
  /// longer than any delay a frame survives on a bus, shorter than a drive takes to restart.
  static constexpr int kLateWindow = 32;
  static_assert(kLateWindow + static_cast<int>(kSlots) < 128, "late and ahead must not overlap");

  CycleAssembler(std::int64_t deadline_ns, std::int64_t resync_ns);

  /// Offer one decoded motor frame read at now_ns (kernel_us: its kernel receive or log time). Nothing is
  /// emitted here: pop() does that.
  void add(const drv::MotorFeedback& frame, std::int64_t now_ns, std::int64_t kernel_us) noexcept;
  /// Cycles still incomplete at their deadline by now_ns are done, stale. Call before add() so that a frame
  /// after its cycle's deadline cannot complete it.
  void expire(std::int64_t now_ns) noexcept;
  /// The oldest pending cycle if it is done, into `out`: its verdict, else kNone (it is still open, or
  /// nothing is pending).
  [[nodiscard]] CycleEvent pop(MotorCycle& out) noexcept;
  /// When pop() next has a cycle: a past time if one is done already, else the earliest deadline of an
  /// open cycle; kNoDeadline when nothing is pending.
  [[nodiscard]] std::int64_t nextDeadlineNs() const noexcept;

  [[nodiscard]] const AssemblerCounters& counters() const { return counters_; }
  /// Forget every pending cycle and the sequence reference.
  void reset() noexcept;

 private:
  enum class SlotState : std::uint8_t { kFree, kOpen, kDone };
  struct Slot {
    SlotState state = SlotState::kFree;
    CycleEvent verdict = CycleEvent::kNone;  ///< when done
    bool overtaken = false;                  ///< when done stale: overtaken rather than at its deadline
    std::uint8_t jumped = 0;                 ///< cycles skipped by the evidence resync that made this slot
    std::int64_t done_ns = 0;                ///< when it was done [ns]
    MotorCycle cycle{};
  };

  Slot& slotOf(std::uint8_t sequence) noexcept { return slots_[sequence & (kSlots - 1)]; }
  /// The pending slot nearest the base, or nullptr.
  [[nodiscard]] const Slot* oldest() const noexcept;
  void finish(Slot& s, std::int64_t now_ns) noexcept;
  void offerOutOfWindow(const drv::MotorFeedback& frame, std::int64_t now_ns,
                        std::int64_t kernel_us) noexcept;

  std::int64_t deadline_ns_;
  std::int64_t resync_ns_;
  std::array<Slot, kSlots> slots_{};
  bool have_base_ = false;
  std::uint8_t base_ = 0;            ///< the last popped sequence: slots hold base+1 .. base+kSlots
  std::int64_t last_popped_ns_ = 0;  ///< when the base was set [ns]
  bool candidate_open_ = false;      ///< out-of-window frames gathering as evidence for a resync
  MotorCycle candidate_{};
  AssemblerCounters counters_{};
};

/// Signed distance a − b of two wrapping 8-bit sequence numbers, in −128..127.
[[nodiscard]] constexpr int sequenceDelta(std::uint8_t a, std::uint8_t b) {
  return static_cast<std::int8_t>(static_cast<std::uint8_t>(a - b));
}

}  // namespace gripforce::daemon::rt
