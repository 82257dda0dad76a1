// SPDX-License-Identifier: MIT
#include "daemon/cycle_assembler.hpp"

namespace gripforce::daemon::rt {
namespace {
// Adds a frame to a cycle being gathered, unless the motor's frame is there already: then it is a repeat or,
// saying something else, a conflict (the mask records it).
enum class Gathered : std::uint8_t { kAdded, kRepeat, kConflict };
Gathered gather(MotorCycle& c, const drv::MotorFeedback& frame, std::int64_t now_ns, std::int64_t kernel_us) {
  const auto bit = static_cast<std::uint8_t>(1u << frame.motor);
  if ((c.received_mask & bit) != 0) {
    if (drv::sameReading(c.motor[frame.motor], frame)) return Gathered::kRepeat;
    c.conflict_mask |= bit;
    return Gathered::kConflict;
  }
  c.received_mask |= bit;
  c.motor[frame.motor] = frame;
  c.last_frame_ns = now_ns;
  c.last_frame_kernel_us = kernel_us;
  return Gathered::kAdded;
}

MotorCycle opened(std::uint8_t sequence, std::int64_t now_ns) {
  MotorCycle c;
  c.sequence = sequence;
  c.first_frame_ns = now_ns;
  return c;
}
}  // namespace

std::array<std::uint8_t, drv::kMotorCount> MotorCycle::status() const {
  std::array<std::uint8_t, drv::kMotorCount> s{};
  for (std::size_t i = 0; i < drv::kMotorCount; ++i) s[i] = motor[i].status;
  return s;
}

CycleAssembler::CycleAssembler(std::int64_t deadline_ns, std::int64_t resync_ns)
    : deadline_ns_(deadline_ns), resync_ns_(resync_ns) {}

void CycleAssembler::reset() noexcept {
  slots_.fill(Slot{});
  have_base_ = false;
  candidate_open_ = false;
}

const CycleAssembler::Slot* CycleAssembler::oldest() const noexcept {
  for (std::size_t d = 1; d <= kSlots; ++d) {
    const Slot& s = slots_[(base_ + d) & (kSlots - 1)];
    if (s.state != SlotState::kFree) return &s;
  }
  return nullptr;
}

void CycleAssembler::finish(Slot& s, std::int64_t now_ns) noexcept {
  s.state = SlotState::kDone;
  s.done_ns = now_ns;
  if (!s.cycle.complete()) {
    s.verdict = CycleEvent::kStale;
  } else {
    s.verdict = s.cycle.conflict_mask != 0 ? CycleEvent::kInconsistent : CycleEvent::kComplete;
    // All of a newer cycle's frames are here: older cycles still open will not complete in order.
    for (std::size_t d = 1; d < kSlots; ++d) {
      const auto seq = static_cast<std::uint8_t>(s.cycle.sequence - d);
      Slot& older = slotOf(seq);
      if (older.state != SlotState::kOpen || older.cycle.sequence != seq) continue;
      older.state = SlotState::kDone;
      older.verdict = CycleEvent::kStale;
      older.overtaken = true;
      older.done_ns = now_ns;
    }
  }
}

void CycleAssembler::expire(std::int64_t now_ns) noexcept {
  for (Slot& s : slots_) {
    if (s.state == SlotState::kOpen && now_ns >= s.cycle.first_frame_ns + deadline_ns_) {
      s.state = SlotState::kDone;
      s.verdict = CycleEvent::kStale;  // inconsistent or not: incomplete either way
      s.done_ns = now_ns;
    }
  }
}

void CycleAssembler::add(const drv::MotorFeedback& frame, std::int64_t now_ns,
                         std::int64_t kernel_us) noexcept {
  ++counters_.frames;
  if (frame.motor >= drv::kMotorCount) return;  // the codec never yields this; defensive

  if (have_base_ && oldest() == nullptr && now_ns - last_popped_ns_ > resync_ns_) {
    have_base_ = false;
    ++counters_.resyncs;
  }
  if (!have_base_) {
    // Nothing to compare with: this frame sets the reference. Should it be a stray one, the drives' frames
    // are out of window and their first complete cycle resynchronises.
    have_base_ = true;
    base_ = static_cast<std::uint8_t>(frame.sequence - 1);
    last_popped_ns_ = now_ns;
    candidate_open_ = false;
  }

  const int d = sequenceDelta(frame.sequence, base_);
  if (d <= 0 && d > -kLateWindow) {
    ++counters_.late;
    return;
  }
  if (d <= 0 || d > static_cast<int>(kSlots)) {
    offerOutOfWindow(frame, now_ns, kernel_us);
    return;
  }
  Slot& s = slotOf(frame.sequence);
  if (s.state == SlotState::kDone) {
    ++counters_.late;
    return;
  }
  if (s.state == SlotState::kFree) {
    s = Slot{};
    s.state = SlotState::kOpen;
    s.cycle = opened(frame.sequence, now_ns);
  }
  switch (gather(s.cycle, frame, now_ns, kernel_us)) {
    case Gathered::kRepeat:
      ++counters_.duplicates;
      return;
    case Gathered::kConflict:
      ++counters_.conflicts;
      return;
    case Gathered::kAdded:
      break;
  }
  if (s.cycle.complete()) finish(s, now_ns);
}

void CycleAssembler::offerOutOfWindow(const drv::MotorFeedback& frame, std::int64_t now_ns,
                                      std::int64_t kernel_us) noexcept {
  ++counters_.out_of_window;
  if (!candidate_open_ || candidate_.sequence != frame.sequence ||
      now_ns >= candidate_.first_frame_ns + deadline_ns_) {
    candidate_ = opened(frame.sequence, now_ns);
    candidate_open_ = true;
  }
  const Gathered g = gather(candidate_, frame, now_ns, kernel_us);
  if (g == Gathered::kConflict) {
    ++counters_.conflicts;
    candidate_open_ = false;  // inconsistent evidence is none
    return;
  }
  if (g == Gathered::kRepeat) ++counters_.duplicates;
  if (!candidate_.complete()) return;

  // A whole consistent cycle outside the window: the drives' sequence moved. What was pending is abandoned
  // (it cannot be ordered against the new sequence) and the candidate is the new oldest cycle, done.
  for (Slot& s : slots_) {
    if (s.state != SlotState::kFree) ++counters_.abandoned;
    s = Slot{};
  }
  ++counters_.resyncs_evidence;
  candidate_open_ = false;
  // Forward (within half the sequence space): cycles were lost, and the estimator's time step must know.
  // Backward: the drives restarted; nothing is known to be missing.
  const int jump = sequenceDelta(candidate_.sequence, base_) - 1;
  base_ = static_cast<std::uint8_t>(candidate_.sequence - 1);
  last_popped_ns_ = now_ns;
  Slot& s = slotOf(candidate_.sequence);
  s.state = SlotState::kOpen;
  s.cycle = candidate_;
  s.jumped = static_cast<std::uint8_t>(jump > 0 ? jump : 0);
  finish(s, now_ns);
}

CycleEvent CycleAssembler::pop(MotorCycle& out) noexcept {
  const Slot* o = oldest();
  if (o == nullptr || o->state != SlotState::kDone) return CycleEvent::kNone;
  Slot& s = slotOf(o->cycle.sequence);
  const int gap = sequenceDelta(s.cycle.sequence, base_) - 1 + s.jumped;
  out = s.cycle;
  out.skipped_before = static_cast<std::uint8_t>(gap);
  counters_.missed_cycles += static_cast<std::uint64_t>(gap);
  switch (s.verdict) {
    case CycleEvent::kComplete:
      ++counters_.complete;
      break;
    case CycleEvent::kInconsistent:
      ++counters_.inconsistent;
      break;
    default:
      ++(s.overtaken ? counters_.stale_overtaken : counters_.stale_deadline);
      break;
  }
  const CycleEvent verdict = s.verdict;
  base_ = s.cycle.sequence;
  last_popped_ns_ = s.done_ns;
  s = Slot{};
  return verdict;
}

std::int64_t CycleAssembler::nextDeadlineNs() const noexcept {
  const Slot* o = oldest();
  if (o == nullptr) return kNoDeadline;
  if (o->state == SlotState::kDone) return o->done_ns;
  std::int64_t t = kNoDeadline;
  for (const Slot& s : slots_) {
    if (s.state == SlotState::kOpen && s.cycle.first_frame_ns + deadline_ns_ < t)
      t = s.cycle.first_frame_ns + deadline_ns_;
  }
  return t;
}

}  // namespace gripforce::daemon::rt
