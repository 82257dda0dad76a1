// SPDX-License-Identifier: MIT
#include "daemon/cycle_assembler.hpp"

namespace gripforce::daemon::rt {

CycleAssembler::CycleAssembler(std::int64_t deadline_ns, std::int64_t resync_ns)
    : deadline_ns_(deadline_ns), resync_ns_(resync_ns) {}

void CycleAssembler::reset() {
  pending_active_ = false;
  have_emitted_ = false;
  skipped_ = 0;
}

void CycleAssembler::start(const drv::MotorFeedback& frame, std::int64_t now_ns) {
  pending_ = MotorCycle{};
  pending_.sequence = frame.sequence;
  pending_.first_frame_ns = now_ns;
  pending_.skipped_before = skipped_;
  skipped_ = 0;
  pending_active_ = true;
}

void CycleAssembler::emitPending(MotorCycle& out, std::int64_t now_ns) {
  out = pending_;
  pending_active_ = false;
  have_emitted_ = true;
  last_emitted_seq_ = out.sequence;
  last_emitted_ns_ = now_ns;
}

CycleEvent CycleAssembler::add(const drv::MotorFeedback& frame, std::int64_t now_ns, std::int64_t kernel_us,
                               MotorCycle& out) {
  ++counters_.frames;
  CycleEvent event = CycleEvent::kNone;
  if (frame.motor >= drv::kMotorCount) return event;  // the codec never yields this; defensive

  if (pending_active_) {
    const int d = sequenceDelta(frame.sequence, pending_.sequence);
    if (d < 0) {
      ++counters_.late;
      return event;
    }
    if (d > 0) {
      // Overtaken: the pending cycle can no longer complete in order.
      ++counters_.stale_overtaken;
      emitPending(out, now_ns);
      event = CycleEvent::kStale;
    }
  }

  if (!pending_active_) {
    if (have_emitted_ && now_ns - last_emitted_ns_ > resync_ns_) {
      have_emitted_ = false;
      ++counters_.resyncs;
    }
    if (have_emitted_) {
      const int d = sequenceDelta(frame.sequence, last_emitted_seq_);
      if (d <= 0) {
        ++counters_.late;
        return event;
      }
      counters_.missed_cycles += static_cast<std::uint64_t>(d - 1);
      skipped_ = static_cast<std::uint8_t>(d - 1);
    }
    start(frame, now_ns);
  }

  const auto bit = static_cast<std::uint8_t>(1u << frame.motor);
  if ((pending_.received_mask & bit) != 0) {
    ++counters_.duplicates;
    return event;
  }
  pending_.received_mask |= bit;
  pending_.motor[frame.motor] = frame;
  pending_.last_frame_ns = now_ns;
  pending_.last_frame_kernel_us = kernel_us;
  if (pending_.complete()) {
    // An overtaking frame starts a new cycle with one frame, so it cannot also complete one (kMotorCount >
    // 1).
    static_assert(drv::kMotorCount > 1);
    ++counters_.complete;
    emitPending(out, now_ns);
    event = CycleEvent::kComplete;
  }
  return event;
}

CycleEvent CycleAssembler::poll(std::int64_t now_ns, MotorCycle& out) {
  if (!pending_active_ || now_ns < pending_.first_frame_ns + deadline_ns_) return CycleEvent::kNone;
  ++counters_.stale_deadline;
  emitPending(out, now_ns);
  return CycleEvent::kStale;
}

std::int64_t CycleAssembler::nextDeadlineNs() const {
  return pending_active_ ? pending_.first_frame_ns + deadline_ns_ : kNoDeadline;
}

}  // namespace gripforce::daemon::rt
