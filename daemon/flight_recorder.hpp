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
#include <time.h>

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "daemon/daemon_config.hpp"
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

  /// Not real-time: write snapshot() to the open file `fd` as a candump -l log on `iface`, then fsync it.
  /// Returns frames written, or -1 with `error` set.
  [[nodiscard]] long long dump(int fd, const std::string& iface, std::string& error) const;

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
  static_assert(sizeof(Slot) == kRecorderSlotBytes, "daemon_config sizes the ring with kRecorderSlotBytes");
};

/// Writes flight-recorder dumps into `[recorder] directory`, which a local process may be able to write to
/// or to trigger dumps into (any raw-CAN process can fake a bus-off error frame). So: the directory is
/// opened without following a symlink (created 0700 if missing); each file is created new (O_EXCL,
/// O_NOFOLLOW, mode 0600) under a name unique to the nanosecond plus a counter, retried on EEXIST, so a
/// planted file or symlink is never written through and two dumps never overwrite each other; a dump sooner
/// than min_interval_s after the previous attempt is skipped (and counted); and after each dump the oldest of
/// our own dumps (regular files of this user named gripforced-*.log) are deleted beyond max_files and
/// max_total_mib, the newest always kept. Not real-time.
class RecorderDumps {
 public:
  explicit RecorderDumps(const RecorderConfig& config) : config_(config) {}

  struct Result {
    enum class Kind : std::uint8_t { kWritten, kRateLimited, kFailed } kind = Kind::kFailed;
    std::string path;           ///< the file written (kWritten), or the one that failed
    long long frames = 0;       ///< frames written
    std::string error;          ///< why it failed (kFailed)
    std::uint64_t skipped = 0;  ///< dumps skipped by the rate limit (so far, or before this attempt)
    std::uint64_t deleted = 0;  ///< old dumps deleted by retention after this one
  };

  /// Dumps `recorder` for `reason` (a word: "bus-off", "requested"). real: wall-clock time for the name;
  /// monotonic_ns: for the rate limit.
  Result write(const FlightRecorder& recorder, const std::string& iface, const char* reason,
               const timespec& real, std::int64_t monotonic_ns);

  /// Our dump file names: "gripforced-YYYYmmddTHHMMSS.nnnnnnnnnZ-CCC-reason.log" (UTC), which sort by time.
  [[nodiscard]] static std::string fileName(const timespec& real, unsigned counter, const char* reason);

 private:
  std::uint64_t enforceRetention(int dir_fd, const std::string& newest);

  RecorderConfig config_;
  std::int64_t last_ns_ = 0;  ///< monotonic time of the last attempt [ns]
  bool any_ = false;          ///< a dump was attempted (last_ns_ is meaningful)
  std::uint64_t skipped_ = 0;
};

}  // namespace gripforce::daemon
