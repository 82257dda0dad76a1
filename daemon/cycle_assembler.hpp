// SPDX-License-Identifier: MIT
#pragma once
// Groups motor frames into control cycles by sequence number (real-time path: no allocation, no system
// calls).
//
// A cycle is the kMotorCount motor frames sharing one sequence number. It is emitted
// clang-format off
//   - complete, as soon as its last motor frame arrives;
//   - stale, when it is still incomplete at its deadline (deadline_ns after its first frame), or when a frame of
//     a newer sequence overtakes it.
// clang-format on
// Sequence numbers wrap at 256 and are compared as signed 8-bit differences: a frame whose sequence is not
// newer than the last emitted cycle (a duplicate, a late frame of an emitted cycle, or reordering across
// cycles) is counted and dropped, so it can never produce a second or a wrong output. A second frame of the
// same motor within a pending cycle is a duplicate: the first is kept. After resync_ns without any emitted
// cycle the reference is forgotten, so drives restarting with any sequence number are accepted.
#include <array>
#include <cstdint>
#include <limits>

#include "drivers/protocol.hpp"

namespace gripforce::daemon::rt {

inline constexpr std::int64_t kNoDeadline = std::numeric_limits<std::int64_t>::max();
inline constexpr std::uint8_t kAllMotors = (1u << drv::kMotorCount) - 1;
static_assert(drv::kMotorCount <= 8, "received_mask is 8 bits");

struct MotorCycle {
  std::uint8_t sequence = 0;                                 ///< the cycle's sequence number
  std::uint8_t received_mask = 0;                            ///< bit i set: motor i's frame arrived
  std::array<drv::MotorFeedback, drv::kMotorCount> motor{};  ///< valid where received_mask says
  std::int64_t first_frame_ns = 0;                           ///< monotonic time the first frame was read [ns]
  std::int64_t last_frame_ns = 0;  ///< monotonic time the latest frame was read [ns]
  std::int64_t last_frame_kernel_us =
      0;                            ///< kernel receive timestamp of the latest frame [µs, CLOCK_REALTIME]
  std::uint8_t skipped_before = 0;  ///< whole cycles missing between the previous emitted cycle and this one

  [[nodiscard]] bool complete() const { return received_mask == kAllMotors; }
};

enum class CycleEvent : std::uint8_t { kNone, kComplete, kStale };

struct AssemblerCounters {
  std::uint64_t frames = 0;           ///< motor frames offered
  std::uint64_t complete = 0;         ///< cycles emitted complete
  std::uint64_t stale_deadline = 0;   ///< cycles emitted stale: incomplete at the deadline
  std::uint64_t stale_overtaken = 0;  ///< cycles emitted stale: a newer sequence arrived first
  std::uint64_t duplicates = 0;       ///< a motor's second frame within one pending cycle (dropped)
  std::uint64_t late = 0;             ///< frames of cycles already emitted or older (dropped)
  std::uint64_t missed_cycles = 0;    ///< sequence numbers never seen at all
  std::uint64_t resyncs = 0;          ///< sequence tracking restarted after a silence
};

class CycleAssembler {
 public:
  CycleAssembler(std::int64_t deadline_ns, std::int64_t resync_ns);

  /// Offer one decoded motor frame read at now_ns. Returns kComplete or kStale with `out` filled when a cycle
  /// is emitted by this frame (at most one per frame), else kNone.
  [[nodiscard]] CycleEvent add(const drv::MotorFeedback& frame, std::int64_t now_ns, std::int64_t kernel_us,
                               MotorCycle& out);

  /// Emit the pending cycle as stale if its deadline has passed.
  [[nodiscard]] CycleEvent poll(std::int64_t now_ns, MotorCycle& out);

  /// Monotonic time at which poll() will emit the pending cycle, or kNoDeadline.
  [[nodiscard]] std::int64_t nextDeadlineNs() const;

  [[nodiscard]] const AssemblerCounters& counters() const { return counters_; }
  void reset();

 private:
  void start(const drv::MotorFeedback& frame, std::int64_t now_ns);
  void emitPending(MotorCycle& out, std::int64_t now_ns);

  std::int64_t deadline_ns_;
  std::int64_t resync_ns_;
  bool pending_active_ = false;
  MotorCycle pending_{};
  bool have_emitted_ = false;
  std::uint8_t last_emitted_seq_ = 0;
  std::int64_t last_emitted_ns_ = 0;
  std::uint8_t skipped_ = 0;
  AssemblerCounters counters_{};
};

/// Signed distance a − b of two wrapping 8-bit sequence numbers, in −128..127.
[[nodiscard]] constexpr int sequenceDelta(std::uint8_t a, std::uint8_t b) {
  return static_cast<std::int8_t>(static_cast<std::uint8_t>(a - b));
}

}  // namespace gripforce::daemon::rt
