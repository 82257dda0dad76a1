// SPDX-License-Identifier: MIT
#include "daemon/cycle_engine.hpp"

#include <cmath>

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
  // A deadline that passed by now is handled before the frame, so the frame cannot complete a cycle that is
  // already stale. Nothing is pending after that, so the frame can only start a new cycle, never emit one:
  // one call emits at most one cycle.
  static_assert(drv::kMotorCount > 1, "a frame that starts a cycle must not also complete it");
  const CycleEvent expired = assembler_.poll(now_ns, cycle_);
  if (expired != CycleEvent::kNone) emit(CycleEvent::kStale);

  drv::MotorFeedback motor;
  const drv::DecodeStatus d = codec_.decodeMotor(frame, motor);
  CycleEvent added = CycleEvent::kNone;
  if (d == drv::DecodeStatus::kOk) {
    added = assembler_.add(motor, now_ns, frame.time_us, cycle_);
    if (added != CycleEvent::kNone) emit(added);
  } else if (d != drv::DecodeStatus::kWrongKind) {
    // Sensor and force frames are valid frames, but not inputs; anything else is counted.
    ++counters_.frames_rejected;
  }
  const CycleEvent emitted = added != CycleEvent::kNone ? added : expired;
  if (emitted != CycleEvent::kNone) takeOffered();  // between cycles
  return emitted;
}

CycleEvent CycleEngine::onTick(std::int64_t now_ns) noexcept {
  const CycleEvent expired = assembler_.poll(now_ns, cycle_);
  if (expired != CycleEvent::kNone) emit(CycleEvent::kStale);
  takeOffered();  // nothing is being estimated: between cycles
  return expired;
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
  for (const auto& j : out) {
    if ((j.flags & est::est_flags::kOutOfDistribution) != 0) {
      ++counters_.out_of_distribution;
      break;
    }
  }
  ++counters_.cycles;
  if (event == CycleEvent::kComplete) {
    ++counters_.complete;
  } else {
    ++counters_.stale;
  }
}

void CycleEngine::takeOffered() noexcept {
  if (exchange_ == nullptr) return;
  est::Estimator* next = exchange_->take();
  if (next == nullptr) return;
  processor_.setEstimator(next);
  ++counters_.model_swaps;
}

}  // namespace rt
}  // namespace gripforce::daemon
