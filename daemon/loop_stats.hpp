// SPDX-License-Identifier: MIT
#pragma once
// Statistics kept by the real-time loop without allocation and read by the housekeeping thread without locks.
// Single writer (the loop): every counter is a relaxed atomic stored with load+store, never a locked RMW, so
// the loop pays plain moves. Readers may see a snapshot that is a few increments inconsistent, never torn.
#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>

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

/// Headline counters of the loop (docs/daemon.md lists each).
struct LoopCounters {
  std::atomic<std::uint64_t> cycles{0};               ///< cycles emitted (complete + stale)
  std::atomic<std::uint64_t> complete{0};             ///< complete cycles estimated
  std::atomic<std::uint64_t> stale{0};                ///< stale cycles (deadline or overtaken)
  std::atomic<std::uint64_t> missed{0};               ///< sequence numbers never seen
  std::atomic<std::uint64_t> duplicates{0};           ///< duplicate motor frames dropped
  std::atomic<std::uint64_t> late{0};                 ///< late or reordered frames dropped
  std::atomic<std::uint64_t> overruns{0};             ///< cycles whose output left after their deadline
  std::atomic<std::uint64_t> frames_rx{0};            ///< frames read from the socket
  std::atomic<std::uint64_t> frames_rejected{0};      ///< frames the codec rejected (wrong DLC, RTR, FD, ...)
  std::atomic<std::uint64_t> frames_tx{0};            ///< force frames written
  std::atomic<std::uint64_t> tx_dropped{0};           ///< force frames dropped: socket full (EAGAIN/ENOBUFS)
  std::atomic<std::uint64_t> rx_dropped_kernel{0};    ///< SO_RXQ_OVFL: frames the kernel dropped for us
  std::atomic<std::uint64_t> error_frames{0};         ///< CAN error frames
  std::atomic<std::uint64_t> bus_off{0};              ///< bus-off events
  std::atomic<std::uint64_t> link_downs{0};           ///< interface went down or away
  std::atomic<std::uint64_t> reopens{0};              ///< socket re-opened after the interface came back
  std::atomic<std::uint64_t> out_of_distribution{0};  ///< cycles with either jaw flagged out of distribution
  std::atomic<std::uint64_t> model_swaps{0};          ///< hot reloads applied
  std::atomic<std::uint64_t> wakeups{0};              ///< loop iterations

  static void set(std::atomic<std::uint64_t>& c, std::uint64_t v) noexcept {
    c.store(v, std::memory_order_relaxed);
  }
  static void bump(std::atomic<std::uint64_t>& c, std::uint64_t by = 1) noexcept {
    c.store(c.load(std::memory_order_relaxed) + by, std::memory_order_relaxed);
  }
  static std::uint64_t get(const std::atomic<std::uint64_t>& c) noexcept {
    return c.load(std::memory_order_relaxed);
  }
};

}  // namespace gripforce::daemon
