// SPDX-License-Identifier: MIT
#pragma once
// The real-time loop of gripforced: one thread, no locks, no heap allocation, no logging, no blocking call
// between reading a cycle's motor frames and writing its force frames.
//
//   wait:    epoll on the CAN socket, a timerfd armed at an absolute CLOCK_MONOTONIC deadline (the pending
//   cycle's
//            deadline or the next heartbeat), and an eventfd other threads use to wake it
//   drain:   rt::receive() until the socket queue is empty; decode; assemble cycles
//   emit:    a complete cycle runs the estimator at once; a stale one is emitted predict-only and flagged
//   between cycles: take a hot-reloaded estimator, publish statistics (relaxed atomics)
//
// Everything it touches (socket buffers, estimators, ring, histogram) is allocated before run().
#include <atomic>
#include <cstdint>
#include <string>

#include "daemon/cycle_assembler.hpp"
#include "daemon/cycle_processor.hpp"
#include "daemon/daemon_config.hpp"
#include "daemon/flight_recorder.hpp"
#include "daemon/loop_stats.hpp"
#include "drivers/can_socket.hpp"
#include "drivers/protocol.hpp"
#include "estimators/estimator.hpp"

namespace gripforce::daemon {

/// Hands a freshly loaded estimator to the loop between cycles, without locks (see rt_loop.cpp for the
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

/// Why the loop asks for the flight recorder to be written.
enum class DumpReason : std::uint8_t { kNone = 0, kBusOff = 1, kOverruns = 2, kRequested = 3 };

class Loop {
 public:
  struct Parts {
    drv::CanSocket& socket;
    FlightRecorder& recorder;
    LoopCounters& counters;
    LatencyHistogram& latency;  ///< last motor frame (kernel RX time) → second force frame written [µs]
    LatencyHistogram& compute;  ///< estimator + encoding time per cycle [µs]
    EstimatorExchange& estimators;
  };

  Loop(const DaemonConfig& config, Parts parts);
  ~Loop();
  Loop(const Loop&) = delete;
  Loop& operator=(const Loop&) = delete;

  /// Set-up (may allocate): epoll, timerfd, eventfd. False with a message on failure.
  [[nodiscard]] bool init(std::string& error);
  /// Run until requestStop(). Returns the number of cycles emitted.
  std::uint64_t run();

  /// Any thread: stop the loop; it returns within one wake-up.
  void requestStop() noexcept;
  /// Any thread: wake the loop (e.g. to take a hot-reloaded estimator promptly).
  void wake() noexcept;

  /// Non-real-time side: a flight-recorder dump requested by the loop, then cleared.
  [[nodiscard]] DumpReason takeDumpRequest() noexcept {
    return static_cast<DumpReason>(dump_request_.exchange(0, std::memory_order_acq_rel));
  }
  /// Minor page faults of the loop thread after its first 1000 cycles (getrusage RUSAGE_THREAD), or -1 if not
  /// yet measured. Written once after warm-up and once when run() returns.
  [[nodiscard]] long long minorFaultsAfterWarmup() const { return faults_after_warmup_.load(); }
  [[nodiscard]] const rt::AssemblerCounters& assemblerCounters() const { return assembler_.counters(); }

 private:
  void drainSocket(std::int64_t now_ns) noexcept;
  void emit(rt::CycleEvent event, const rt::MotorCycle& cycle) noexcept;
  void armTimer(std::int64_t deadline_ns) noexcept;
  void publishCounters() noexcept;
  void takeEstimator() noexcept;
  void linkDown() noexcept;
  void tryReopen() noexcept;

  const DaemonConfig& config_;
  Parts parts_;
  drv::Codec codec_;
  rt::CycleAssembler assembler_;
  rt::CycleProcessor processor_;
  std::int64_t deadline_ns_;
  std::int64_t heartbeat_ns_;
  int socket_fd_ = -1;
  bool link_down_ = false;
  int epoll_fd_ = -1;
  int timer_fd_ = -1;
  int event_fd_ = -1;
  std::int64_t armed_ns_ = 0;
  std::int64_t next_heartbeat_ns_ = 0;
  bool overran_previous_ = false;
  std::uint64_t overruns_this_second_ = 0;
  std::int64_t overrun_window_start_ns_ = 0;
  std::uint64_t cycles_ = 0;
  long long faults_at_warmup_ = -1;
  std::atomic<long long> faults_after_warmup_{-1};
  std::atomic<bool> stop_{false};
  std::atomic<std::uint8_t> dump_request_{0};
  std::array<drv::CanFrame, drv::CanSocket::kBatch> rx_{};
  rt::ForceFrames tx_{};
  rt::MotorCycle cycle_{};
};

}  // namespace gripforce::daemon
