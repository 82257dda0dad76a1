// SPDX-License-Identifier: MIT
#pragma once
// The flight recorder: the last N seconds of input and output frames in a ring allocated once at start-up.
// The loop pushes (real-time: a copy into a slot, two release stores); another thread snapshots the ring and
// writes it as a `candump -l` log, so any incident can be replayed with canplayer.
//
// Each slot is a tiny seqlock: its stamp is odd while the loop writes it and 2·(index + 1) when done. A
// reader keeps a slot only if the stamp is the same even value before and after its copy, so a slot
// overwritten during the snapshot is dropped rather than torn. The frame is held as atomic 64-bit words
// (release stores, acquire loads), so a concurrent copy is no data race (ThreadSanitizer-clean) and costs the
// loop plain moves on x86.
#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "drivers/can_frame.hpp"

namespace gripforce::daemon {

class FlightRecorder {
 public:
  /// capacity frames (e.g. duration × frames per second); 0 disables recording.
  explicit FlightRecorder(std::size_t capacity);

  /// Real-time: record one frame (kernel RX timestamp or TX time in frame.time_us).
  void push(const drv::CanFrame& frame) noexcept;

  [[nodiscard]] std::size_t capacity() const { return capacity_; }
  [[nodiscard]] std::uint64_t pushed() const { return next_.load(std::memory_order_relaxed); }

  /// Not real-time: the frames currently held, oldest first (torn slots skipped).
  [[nodiscard]] std::vector<drv::CanFrame> snapshot() const;

  /// Not real-time: write snapshot() to `path` as a candump -l log on `iface`. Returns frames written, or -1
  /// with `error` set.
  [[nodiscard]] long long dump(const std::string& path, const std::string& iface, std::string& error) const;

 private:
  static_assert(std::is_trivially_copyable_v<drv::CanFrame> && sizeof(drv::CanFrame) % 8 == 0,
                "a slot holds a frame as 64-bit words");
  static constexpr std::size_t kFrameWords = sizeof(drv::CanFrame) / 8;
  struct Slot {
    std::atomic<std::uint64_t> stamp{0};
    std::array<std::atomic<std::uint64_t>, kFrameWords> words{};
  };
  std::size_t capacity_;
  std::unique_ptr<Slot[]> slots_;
  std::atomic<std::uint64_t> next_{0};  ///< frames pushed so far (single writer)
};

}  // namespace gripforce::daemon
