// SPDX-License-Identifier: MIT
#pragma once
// The cycle engine: everything gripforced does between reading a frame and sending a cycle's force frames,
// with the clock passed in. The daemon's loop (daemon/rt_loop.cpp) drives it with CLOCK_MONOTONIC and offline
// replay (`gripforce eval`, tools/evaluation.cpp) with the log's timestamps, so both run the same code in the
// same order and the daemon's forces equal the offline ones bit for bit.
//
//   onFrame(frame, now)  first the deadlines that passed by `now` (those cycles go stale), then decode and
//                        assemble the frame; the oldest cycle, if done, is estimated and encoded
//   onTick(now)          the same without a frame (timer, heartbeat, end of a log)
//   outbox()             the two force frames of the cycle just emitted, for the caller to stamp and send
//   onSent(sent)         the caller sent them at `sent`: after the cycle's deadline is an overrun, which sets
//                        flag bit5 on the next cycle's frames
//   nextDeadlineNs()     when onTick() must run next (the loop arms its timer there); a past time when
//                        another cycle is done already
//
// One call emits at most one cycle, so a caller calls onTick() again while nextDeadlineNs() has passed.
// Cycles leave in sequence order. Between cycles (after an emission, and in every onTick) the engine takes
// an estimator offered through an EstimatorExchange. Real-time: no allocation, no system calls, no locks.
#include <atomic>
#include <cstdint>

#include "daemon/cycle_assembler.hpp"
#include "daemon/cycle_processor.hpp"
#include "daemon/daemon_config.hpp"
#include "drivers/can_frame.hpp"
#include "drivers/protocol.hpp"
#include "estimators/estimator.hpp"

namespace gripforce::daemon {

/// Hands a freshly loaded estimator to the loop between cycles, without locks (see cycle_engine.cpp for the
/// order).
class EstimatorExchange {
 public:
  /// Non-real-time side: offer an estimator; false if the previous offer was not taken yet.
  bool offer(est::Estimator* next) noexcept;
  /// Non-real-time side: the estimator the loop runs now (never touch it), and whether an offer is pending.
  [[nodiscard]] est::Estimator* inUse() const noexcept { return in_use_.load(std::memory_order_acquire); }
  [[nodiscard]] bool offerPending() const noexcept {
    return offered_.load(std::memory_order_acquire) != nullptr;
  }
  /// Real-time side: the offered estimator if there is one (then it is in use), else nullptr.
  [[nodiscard]] est::Estimator* take() noexcept;
  /// Set-up: the estimator in use before the loop starts.
  void setInitial(est::Estimator* e) noexcept { in_use_.store(e, std::memory_order_release); }

 private:
  std::atomic<est::Estimator*> offered_{nullptr};
  std::atomic<est::Estimator*> in_use_{nullptr};
};

namespace rt {

/// The times a LoopConfig implies. cycleTiming() is the one place they are derived.
struct CycleTiming {
  std::int64_t deadline_ns = 0;  ///< a cycle still incomplete this long after its first frame is stale [ns]
  std::int64_t resync_ns = 0;    ///< this long without an emitted cycle, any sequence is accepted again [ns]
  double period_s = 0.0;         ///< nominal control period [s]
};
[[nodiscard]] CycleTiming cycleTiming(const LoopConfig& loop) noexcept;

/// What the engine counts. Plain integers: only the thread driving the engine touches them (the daemon's
/// loop publishes them to other threads in its LoopSnapshot).
struct EngineCounters {
  std::uint64_t frames_rejected = 0;      ///< frames the codec rejected (wrong DLC, RTR, FD, unknown ID, ...)
  std::uint64_t cycles = 0;               ///< cycles emitted (complete + stale + inconsistent)
  std::uint64_t complete = 0;             ///< complete cycles estimated
  std::uint64_t stale = 0;                ///< stale cycles (deadline or overtaken)
  std::uint64_t inconsistent = 0;         ///< cycles where a motor sent two different frames (not estimated)
  std::uint64_t degraded = 0;             ///< complete cycles sent degraded: a drive not ready, no model, ...
  std::uint64_t overruns = 0;             ///< cycles sent after their deadline (onSent)
  std::uint64_t out_of_distribution = 0;  ///< cycles with either jaw flagged out of distribution
  std::uint64_t model_swaps = 0;          ///< offered estimators taken
};

/// The cycle the last onFrame()/onTick() emitted.
struct Outbox {
  ForceFrames frames{};                   ///< left (0x210), right (0x211); latency field 0 until stamped
  CycleEvent event = CycleEvent::kNone;   ///< the cycle's verdict; kNone before the first emission
  std::int64_t last_frame_kernel_us = 0;  ///< kernel receive time of the cycle's latest frame [µs, REALTIME]
  std::int64_t deadline_ns = 0;           ///< the cycle's deadline: sent after it is an overrun [ns]
};

/// What onSent() found.
enum class SendVerdict : std::uint8_t {
  kInTime,        ///< sent by the cycle's deadline (or nothing was waiting to be sent)
  kOverrun,       ///< sent after it: counted, bit5 on the next cycle
  kOverrunBurst,  ///< an overrun that completes [recorder] overrun_burst within one second
};

class CycleEngine {
 public:
  /// Uses config.protocol, config.loop and config.recorder.overrun_burst. exchange: where hot-reloaded
  /// estimators are offered; nullptr = only setEstimator() changes the estimator.
  explicit CycleEngine(const DaemonConfig& config, EstimatorExchange* exchange = nullptr);
  CycleEngine(const CycleEngine&) = delete;
  CycleEngine& operator=(const CycleEngine&) = delete;

  /// Set-up or between cycles: the estimator to run (nullptr = none: degraded outputs); resets it.
  void setEstimator(est::Estimator* estimator) noexcept;
  [[nodiscard]] est::Estimator* estimator() const noexcept { return processor_.estimator(); }

  /// One received frame at now_ns (frame.time_us is its kernel receive or log time). Returns the event of the
  /// cycle emitted into outbox() (kNone: nothing to send).
  [[nodiscard]] CycleEvent onFrame(const drv::CanFrame& frame, std::int64_t now_ns) noexcept;
  /// The clock advanced to now_ns without a frame (timer, heartbeat, end of a log).
  [[nodiscard]] CycleEvent onTick(std::int64_t now_ns) noexcept;
  /// The caller sent outbox() at sent_ns. A caller without a send time (offline replay) never calls it, so
  /// its outputs carry no overrun.
  [[nodiscard]] SendVerdict onSent(std::int64_t sent_ns) noexcept;
  /// When onTick() will emit a cycle (a past time: at once), or kNoDeadline.
  [[nodiscard]] std::int64_t nextDeadlineNs() const noexcept { return assembler_.nextDeadlineNs(); }
  /// Forget the pending cycles and the sequence reference (the link was re-opened; drives may have
  /// restarted).
  void resetAssembly() noexcept { assembler_.reset(); }

  [[nodiscard]] Outbox& outbox() noexcept { return outbox_; }
  [[nodiscard]] const drv::Codec& codec() const noexcept { return codec_; }
  [[nodiscard]] const CycleTiming& timing() const noexcept { return timing_; }
  [[nodiscard]] const EngineCounters& counters() const noexcept { return counters_; }
  [[nodiscard]] const AssemblerCounters& assemblerCounters() const noexcept { return assembler_.counters(); }

 private:
  CycleEvent emitNext() noexcept;
  void emit(CycleEvent event) noexcept;
  void takeOffered() noexcept;

  drv::Codec codec_;
  CycleTiming timing_;
  std::int64_t overrun_burst_;
  EstimatorExchange* exchange_;
  CycleAssembler assembler_;
  CycleProcessor processor_;  ///< references codec_
  MotorCycle cycle_{};
  Outbox outbox_{};
  EngineCounters counters_{};
  bool awaiting_send_ = false;     ///< an emission onSent() has not seen yet
  bool overran_previous_ = false;  ///< the last cycle sent overran: bit5 on the next one
  std::uint64_t overruns_this_second_ = 0;
  std::int64_t overrun_window_start_ns_ = 0;
};

}  // namespace rt
}  // namespace gripforce::daemon
