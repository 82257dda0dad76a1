// SPDX-License-Identifier: MIT
#pragma once
// A candump log as control cycles: the four motor frames (0x110..0x113) and the force-sensor frame (0x300)
// of one cycle share a sequence number; this pairs them. Used by `gripforce train` and the
// daemon tests. Offline code: allocates, throws std::runtime_error naming the file on unreadable input.
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "drivers/candump_log.hpp"
#include "drivers/protocol.hpp"
#include "estimators/estimator.hpp"

namespace gripforce::cli {

/// One control cycle as recorded.
struct RecordedCycle {
  std::int64_t time_us = 0;      ///< log time of the cycle's first motor frame [µs since the epoch]
  std::uint8_t sequence = 0;     ///< cycle sequence number (wraps at 256)
  std::uint8_t motors_seen = 0;  ///< bit i set: motor i's frame arrived
  std::array<double, drv::kMotorCount> position_rad{};    ///< motor positions [rad]
  std::array<double, drv::kMotorCount> torque_nm{};       ///< motor torques [N·m]
  std::array<std::uint8_t, drv::kMotorCount> status{};    ///< motor_status bits
  bool has_force = false;                                 ///< the sensor frame of this cycle arrived
  std::array<double, drv::kJawCount> measured_force_n{};  ///< measured grip force left, right [N]

  std::uint8_t motors_conflicting = 0;  ///< bit i set: motor i sent two different frames for this cycle

  [[nodiscard]] bool complete() const { return motors_seen == 0x0F; }
  /// A training sample: complete, consistent (no motor sent two different frames) and without a drive
  /// fault. A disabled drive is not checked here: a bench may have one jaw's drive only (docs/import.md).
  [[nodiscard]] bool usable() const;
  /// The estimator input of this cycle (dt_s from the previous cycle's time, if known).
  [[nodiscard]] est::CycleInput input(double dt_s) const;
};

struct Recording {
  std::vector<RecordedCycle> cycles;   ///< in log order
  std::uint64_t frames = 0;            ///< frame lines read
  std::uint64_t dropped_frames = 0;    ///< candump DROPCOUNT total: frames the capture lost
  std::uint64_t rejected_frames = 0;   ///< frames the codec rejected (unknown ID, wrong DLC, ...)
  std::uint64_t duplicate_frames = 0;  ///< a motor frame repeated within its cycle (the first one is kept;
                                       ///< if they differ, the cycle is inconsistent and not usable)
  std::uint64_t orphan_sensor_frames = 0;  ///< sensor frames with no recent motor cycle of their sequence
  std::uint64_t force_frames = 0;          ///< estimated-force frames (ignored here)
  /// Distinct IDs (without flag bits) of the frames the protocol map does not know, ascending, at most
  /// kMaxListedUnknownIds: what a log recorded with another map carries instead.
  std::vector<std::uint32_t> unknown_ids;
  bool more_unknown_ids = false;  ///< more distinct unknown IDs than unknown_ids lists

  [[nodiscard]] std::size_t completeCycles() const;
  [[nodiscard]] std::size_t cyclesWithForce() const;  ///< usable cycles with a measured force
  /// Median interval between consecutive complete cycles [s]; 0 if fewer than two.
  [[nodiscard]] double medianCyclePeriod_s() const;
};

/// Cycles are matched by sequence number within a window of this many most recent cycles (far below the
/// 256-cycle wrap, so a late frame can never join the wrong lap of the counter).
inline constexpr std::size_t kPairingWindowCycles = 32;
/// Unknown IDs a Recording lists (a hint in messages, not a statistic).
inline constexpr std::size_t kMaxListedUnknownIds = 16;

/// Pairs the frames of already-read log records.
[[nodiscard]] Recording pairCycles(const std::vector<drv::CandumpRecord>& records,
                                   const drv::ProtocolConfig& protocol);

/// Reads a candump log and pairs it (throws std::runtime_error("path:line: ...") on a malformed file).
[[nodiscard]] Recording loadRecording(const std::string& path, const drv::ProtocolConfig& protocol = {});

}  // namespace gripforce::cli
