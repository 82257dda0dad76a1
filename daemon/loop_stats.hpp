// SPDX-License-Identifier: MIT
#pragma once
// Statistics kept by the real-time loop without allocation and read by the housekeeping thread without locks.
// Counters: the loop counts in plain integers and publishes all of them between cycles as one LoopSnapshot
// through a seqlock (LoopStatus), so a reader sees one consistent set. Histograms: single writer, relaxed
// atomics stored with load+store (never a locked RMW), so the loop pays plain moves; a reader may see a
// summary a few samples inconsistent, never torn.
#include <array>
#include <atomic>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <thread>
#include <type_traits>

namespace gripforce::daemon {

/// Cyclictest-style latency histogram: 1 µs buckets from 0 to max_us, plus an overflow bucket.
class LatencyHistogram {
 public:
  explicit LatencyHistogram(std::size_t max_us);

  /// Real-time: record one sample [µs] (negative samples count as 0).
  void record(std::int64_t latency_us) noexcept;

  struct Summary {
    std::uint64_t count = 0;
    std::int64_t min_us = 0, max_us = 0;
    double avg_us = 0.0;
    std::int64_t p50_us = 0, p99_us = 0, p999_us = 0;  ///< bucket upper edges; overflow reports max
    std::uint64_t overflows = 0;                       ///< samples above the histogram range
  };
  [[nodiscard]] Summary summary() const;
  [[nodiscard]] std::size_t buckets() const { return size_; }
  [[nodiscard]] std::uint64_t bucket(std::size_t i) const {
    return counts_[i].load(std::memory_order_relaxed);
  }

 private:
  static void bump(std::atomic<std::uint64_t>& c) noexcept {
    c.store(c.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
  }
  std::size_t size_;                                      ///< max_us + 1 buckets
  std::unique_ptr<std::atomic<std::uint64_t>[]> counts_;  ///< allocated once at construction
  std::atomic<std::uint64_t> overflow_{0};
  std::atomic<std::uint64_t> count_{0};
  std::atomic<std::int64_t> sum_us_{0};
  std::atomic<std::int64_t> min_us_{0};
  std::atomic<std::int64_t> max_us_{0};
};

/// Counters of the loop's own I/O. Plain integers: only the loop thread touches them; other threads see them
/// in the LoopSnapshot the loop publishes.
struct LoopIoCounters {
  std::uint64_t wakeups = 0;      ///< loop iterations
  std::uint64_t frames_rx = 0;    ///< frames read from the socket
  std::uint64_t frames_tx = 0;    ///< force frames written
  std::uint64_t tx_dropped = 0;   ///< force frames dropped: socket full (EAGAIN/ENOBUFS)
  std::uint64_t bus_off = 0;      ///< bus-off events
  std::uint64_t link_downs = 0;   ///< interface went down or away
  std::uint64_t reopens = 0;      ///< socket re-opened after the interface came back
  std::uint64_t syscalls = 0;     ///< system calls the loop made itself (the socket counts its own)
  std::uint64_t clock_reads = 0;  ///< clock_gettime calls (vDSO) of the loop
};

/// Everything housekeeping reads of the loop's counters, as one consistent value (docs/daemon.md lists each).
/// The loop publishes it between cycles through a LoopStatus; nothing else of the loop's state crosses
/// threads but the histograms (relaxed atomics), the estimator exchange and the stop/dump flags.
struct LoopSnapshot {
  std::uint64_t cycles = 0;             ///< cycles emitted (complete + stale + inconsistent)
  std::uint64_t complete = 0;           ///< complete cycles estimated
  std::uint64_t stale = 0;              ///< stale cycles (deadline or overtaken)
  std::uint64_t stale_deadline = 0;     ///< of which incomplete at their deadline
  std::uint64_t stale_overtaken = 0;    ///< of which overtaken by a newer complete cycle
  std::uint64_t inconsistent = 0;       ///< cycles where a motor sent two different frames (not estimated)
  std::uint64_t degraded = 0;           ///< complete cycles sent degraded: a drive not ready, no model, ...
  std::uint64_t conflicts = 0;          ///< motor frames differing from their motor's earlier one
  std::uint64_t out_of_window = 0;      ///< frames too far ahead of the sequence (dropped unless they resync)
  std::uint64_t resyncs_evidence = 0;   ///< sequence moved to a complete out-of-window cycle
  std::uint64_t abandoned = 0;          ///< pending cycles dropped by such a resync
  std::uint64_t missed = 0;             ///< sequence numbers never seen
  std::uint64_t duplicates = 0;         ///< identical repeats of a motor frame dropped
  std::uint64_t late = 0;               ///< late or reordered frames dropped
  std::uint64_t resyncs = 0;            ///< sequence tracking restarted after a silence
  std::uint64_t overruns = 0;           ///< cycles whose output left after their deadline
  std::uint64_t frames_rx = 0;          ///< frames read from the socket
  std::uint64_t frames_rejected = 0;    ///< frames the codec rejected (wrong DLC, RTR, FD, ...)
  std::uint64_t frames_tx = 0;          ///< force frames written
  std::uint64_t tx_dropped = 0;         ///< force frames dropped: socket full (EAGAIN/ENOBUFS)
  std::uint64_t rx_dropped_kernel = 0;  ///< SO_RXQ_OVFL: frames the kernel dropped for us
  std::uint64_t error_frames = 0;       ///< CAN error frames
  std::uint64_t bus_off = 0;            ///< bus-off events
  std::uint64_t link_downs = 0;         ///< interface went down or away
  std::uint64_t reopens = 0;            ///< socket re-opened after the interface came back
  std::uint64_t out_of_distribution = 0;  ///< cycles with either jaw flagged out of distribution
  std::uint64_t model_swaps = 0;          ///< hot reloads applied
  std::uint64_t wakeups = 0;              ///< loop iterations
  std::uint64_t syscalls = 0;     ///< system calls of the loop thread in run() (socket re-opens aside)
  std::uint64_t clock_reads = 0;  ///< clock_gettime calls of the loop thread
  /// Per jaw (left, right): est::SessionOffsetState of the estimator in use (0 off), as a seqlock word.
  std::array<std::uint64_t, 2> session_offset_state{};
  std::array<double, 2> session_offset_nm{};  ///< δ subtracted from each jaw's drive torque now [N·m]
};

/// A single-writer seqlock over a value made of 64-bit words. The writer never waits; a reader retries while
/// a publish is in progress, so it gets the value of one publish, never a mix of two. Every word is a relaxed
/// atomic and the sequence orders them (release stores, acquire loads), so there is no data race in the C++
/// sense and ThreadSanitizer has nothing to report.
template <typename T>
class Seqlock {
  static_assert(std::is_trivially_copyable_v<T> && sizeof(T) % sizeof(std::uint64_t) == 0,
                "a Seqlock value is copied as 64-bit words");
  static constexpr std::size_t kWords = sizeof(T) / sizeof(std::uint64_t);

 public:
  /// The one writer (real-time: no allocation, no system call, never blocks).
  void publish(const T& value) noexcept {
    const auto w = std::bit_cast<std::array<std::uint64_t, kWords>>(value);
    const std::uint64_t s = sequence_.load(std::memory_order_relaxed);
    sequence_.store(s + 1, std::memory_order_relaxed);  // odd: a publish is in progress
    // Release stores: a reader that sees any new word also sees the odd sequence on its second load.
    for (std::size_t i = 0; i < kWords; ++i) words_[i].store(w[i], std::memory_order_release);
    sequence_.store(s + 2, std::memory_order_release);
  }

  /// Any other thread: the last value published (T{} before the first).
  [[nodiscard]] T read() const noexcept {
    std::array<std::uint64_t, kWords> w;
    for (;;) {
      const std::uint64_t before = sequence_.load(std::memory_order_acquire);
      if ((before & 1) == 0) {
        // Acquire loads keep the second sequence load after them.
        for (std::size_t i = 0; i < kWords; ++i) w[i] = words_[i].load(std::memory_order_acquire);
        if (sequence_.load(std::memory_order_relaxed) == before) break;
      }
      std::this_thread::yield();  // the writer is mid-publish (a few dozen stores)
    }
    return std::bit_cast<T>(w);
  }

  /// Publishes so far (tests, and readers that want to know whether anything changed).
  [[nodiscard]] std::uint64_t publishes() const noexcept {
    return sequence_.load(std::memory_order_acquire) / 2;
  }

 private:
  std::atomic<std::uint64_t> sequence_{0};
  std::array<std::atomic<std::uint64_t>, kWords> words_{};
};

/// The loop's side of the real-time/housekeeping boundary: the one snapshot housekeeping reads.
using LoopStatus = Seqlock<LoopSnapshot>;

}  // namespace gripforce::daemon
