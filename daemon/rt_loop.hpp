// SPDX-License-Identifier: MIT
#pragma once
// The real-time loop of gripforced: one thread, no locks, no heap allocation, no logging, no blocking call
// between reading a cycle's motor frames and writing its force frames. It is the I/O around the cycle engine
// (daemon/cycle_engine.hpp), which holds the cycle logic:
//
//   wait:    epoll_pwait2 on the CAN socket and an eventfd other threads use to wake it, with a nanosecond
//            timeout to the engine's next deadline or the next heartbeat (CLOCK_MONOTONIC)
//   drain:   rt::receive() until the socket queue is empty; each frame → CycleEngine::onFrame(frame, now)
//   tick:    CycleEngine::onTick(now) after the drain
//   send:    whatever the engine emitted, with the latency field stamped just before the frames leave, in one
//            sendmmsg
//
// A steady cycle (its frames read in one wake-up) costs 3 system calls (epoll_pwait2, recvmmsg, sendmmsg) and
// 2 clock reads (the wake-up, the send); each further wake-up within a cycle costs 2 calls and 1 read. The
// loop counts both (LoopSnapshot::syscalls, clock_reads; tests/rt_loop_test.cpp checks them against strace).
//   publish: one LoopSnapshot of every counter, through a seqlock (LoopStatus), for housekeeping
//
// Everything it touches (socket buffers, engine, estimators, ring, histograms) is allocated before run().
#include <sys/epoll.h>

#include <array>
#include <atomic>
#include <cstdint>
#include <string>

#include "daemon/cycle_engine.hpp"
#include "daemon/daemon_config.hpp"
#include "daemon/flight_recorder.hpp"
#include "daemon/loop_stats.hpp"
#include "drivers/can_socket.hpp"
#include "drivers/protocol.hpp"

namespace gripforce::daemon {

/// Why the loop asks for the flight recorder to be written.
enum class DumpReason : std::uint8_t { kNone = 0, kBusOff = 1, kOverruns = 2, kRequested = 3 };

class Loop {
 public:
  struct Parts {
    drv::CanSocket& socket;
    FlightRecorder& recorder;
    LoopStatus& status;         ///< where the loop publishes its counters (the only counters others read)
    LatencyHistogram& latency;  ///< last motor frame (kernel RX time) → second force frame written [µs]
    LatencyHistogram& compute;  ///< estimator + encoding + sending time per cycle [µs]
    EstimatorExchange& estimators;
  };

  Loop(const DaemonConfig& config, Parts parts);
  ~Loop();
  Loop(const Loop&) = delete;
  Loop& operator=(const Loop&) = delete;

  /// Set-up (may allocate): epoll, eventfd, a clock-step timerfd. False with a message on failure.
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

 private:
  void drainSocket(std::int64_t now_ns) noexcept;
  void sendOutbox() noexcept;
  /// CLOCK_MONOTONIC, counted, kept in last_ns_ [ns].
  std::int64_t clockNs() noexcept;
  void syncRealtimeOffset() noexcept;
  [[nodiscard]] bool armClockStepWatch() noexcept;
  /// epoll_pwait2 until wake_at_ns (CLOCK_MONOTONIC) at the latest; counted.
  int waitEvents(epoll_event* events, int max_events, std::int64_t wake_at_ns) noexcept;
  void publish() noexcept;
  void linkDown() noexcept;
  void tryReopen() noexcept;

  const DaemonConfig& config_;
  Parts parts_;
  rt::CycleEngine engine_;
  LoopIoCounters io_{};
  std::int64_t heartbeat_ns_;
  int socket_fd_ = -1;
  bool link_down_ = false;
  bool reopen_unconfirmed_ = false;  ///< re-opened after a down; no drain has shown the interface up yet
  int epoll_fd_ = -1;
  int event_fd_ = -1;
  int clock_fd_ = -1;                    ///< timerfd cancelled when CLOCK_REALTIME is set (a step)
  std::int64_t last_ns_ = 0;             ///< the latest CLOCK_MONOTONIC read [ns]
  std::int64_t realtime_offset_us_ = 0;  ///< CLOCK_REALTIME − CLOCK_MONOTONIC since the last step [µs]
  std::uint64_t socket_syscalls_at_start_ = 0;  ///< the socket's system calls before run()
  std::int64_t next_heartbeat_ns_ = 0;
  long long faults_at_warmup_ = -1;
  std::atomic<long long> faults_after_warmup_{-1};
  std::atomic<bool> stop_{false};
  std::atomic<std::uint8_t> dump_request_{0};
  std::array<drv::CanFrame, drv::CanSocket::kBatch> rx_{};
};

}  // namespace gripforce::daemon
