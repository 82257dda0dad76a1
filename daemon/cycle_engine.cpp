// SPDX-License-Identifier: MIT
#include "daemon/cycle_engine.hpp"

#include <cmath>

#include "estimators/session_offset.hpp"

namespace gripforce::daemon {

// Order matters for a lock-free hand-over. The loop publishes in_use_ before it clears offered_, so the other
// side, seeing no pending offer (acquire), also sees which estimator is in use and never loads into it.
bool EstimatorExchange::offer(est::Estimator* next) noexcept {
  est::Estimator* expected = nullptr;
  return offered_.compare_exchange_strong(expected, next, std::memory_order_acq_rel);
}

est::Estimator* EstimatorExchange::take() noexcept {
  est::Estimator* next = offered_.load(std::memory_order_acquire);
  if (next == nullptr) return nullptr;
  in_use_.store(next, std::memory_order_release);
  offered_.store(nullptr, std::memory_order_release);
  return next;
}

namespace rt {
namespace {
constexpr std::int64_t kNsPerS = 1'000'000'000;
}  // namespace

CycleTiming cycleTiming(const LoopConfig& loop) noexcept {
  const auto period_us = static_cast<double>(loop.control_period_us);
  CycleTiming t;
  t.deadline_ns = static_cast<std::int64_t>(std::llround(loop.deadline_periods * period_us * 1e3));
  t.resync_ns = static_cast<std::int64_t>(std::llround(loop.resync_s * 1e9));
  t.period_s = period_us * 1e-6;
  return t;
}

CycleEngine::CycleEngine(const DaemonConfig& config, EstimatorExchange* exchange)
    : codec_(config.protocol),
      timing_(cycleTiming(config.loop)),
      overrun_burst_(config.recorder.overrun_burst),
      exchange_(exchange),
      assembler_(timing_.deadline_ns, timing_.resync_ns),
      processor_(codec_, timing_.period_s) {}

void CycleEngine::setEstimator(est::Estimator* estimator) noexcept { processor_.setEstimator(estimator); }

CycleEvent CycleEngine::onFrame(const drv::CanFrame& frame, std::int64_t now_ns) noexcept {
  // Deadlines that passed by now are handled before the frame, so the frame cannot complete a cycle that is
  // already stale.
  assembler_.expire(now_ns);
  drv::MotorFeedback motor;
  const drv::DecodeStatus d = codec_.decodeMotor(frame, motor);
  if (d == drv::DecodeStatus::kOk) {
    assembler_.add(motor, now_ns, frame.time_us);
  } else if (d != drv::DecodeStatus::kWrongKind) {
    // Sensor and force frames are valid frames, but not inputs; anything else is counted.
    ++counters_.frames_rejected;
  }
  return emitNext();
}

CycleEvent CycleEngine::onTick(std::int64_t now_ns) noexcept {
  assembler_.expire(now_ns);
  const CycleEvent e = emitNext();
  if (e == CycleEvent::kNone) takeOffered();  // nothing is being estimated: between cycles
  return e;
}

CycleEvent CycleEngine::emitNext() noexcept {
  const CycleEvent e = assembler_.pop(cycle_);
  if (e == CycleEvent::kNone) return e;
  emit(e);
  takeOffered();  // between cycles
  return e;
}

SendVerdict CycleEngine::onSent(std::int64_t sent_ns) noexcept {
  if (!awaiting_send_) return SendVerdict::kInTime;
  awaiting_send_ = false;
  overran_previous_ = sent_ns > outbox_.deadline_ns;
  if (!overran_previous_) return SendVerdict::kInTime;
  ++counters_.overruns;
  if (sent_ns - overrun_window_start_ns_ > kNsPerS) {
    overrun_window_start_ns_ = sent_ns;
    overruns_this_second_ = 0;
  }
  return ++overruns_this_second_ == static_cast<std::uint64_t>(overrun_burst_) ? SendVerdict::kOverrunBurst
                                                                               : SendVerdict::kOverrun;
}

void CycleEngine::emit(CycleEvent event) noexcept {
  const est::CycleOutput& out = processor_.process(event, cycle_, overran_previous_, 0.0, outbox_.frames);
  overran_previous_ = false;  // carried by this cycle; onSent() says whether this one overran
  outbox_.event = event;
  outbox_.last_frame_kernel_us = cycle_.last_frame_kernel_us;
  outbox_.deadline_ns = cycle_.first_frame_ns + timing_.deadline_ns;
  awaiting_send_ = true;
  std::uint8_t either = 0;  // the flags of either jaw
  for (const auto& j : out) either |= j.flags;
  if ((either & est::est_flags::kOutOfDistribution) != 0) ++counters_.out_of_distribution;
  ++counters_.cycles;
  if (event == CycleEvent::kComplete) {
    ++counters_.complete;
    if ((either & est::est_flags::kDegraded) != 0) ++counters_.degraded;
  } else if (event == CycleEvent::kInconsistent) {
    ++counters_.inconsistent;
  } else {
    ++counters_.stale;
  }
}

void CycleEngine::takeOffered() noexcept {
  if (exchange_ == nullptr || !exchange_->offerPending()) return;
  // A reload keeps the session's calibration (the jaw may be closed now: no new start-up window). Copied
  // before take(): once the new one is in use, housekeeping may free the previous one.
  const est::Estimator* previous = processor_.estimator();
  const bool carry = previous != nullptr && previous->sessionOffset() != nullptr;
  est::SessionOffsetStatus session{};
  if (carry) session = *previous->sessionOffset();
  est::Estimator* next = exchange_->take();
  if (next == nullptr) return;
  processor_.setEstimator(next);
  if (carry) next->continueSession(session);
  ++counters_.model_swaps;
}

}  // namespace rt
}  // namespace gripforce::daemon
