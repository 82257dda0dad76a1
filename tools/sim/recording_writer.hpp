// SPDX-License-Identifier: MIT
#pragma once
// Writes a simulated recording as a `candump -l` log in the default protocol plus its truth CSV
// (<log>.truth.csv; columns in docs/simulator.md, "Output").
#include <array>
#include <cstdint>
#include <string>

#include "drivers/can_frame.hpp"
#include "drivers/protocol.hpp"
#include "tools/sim/simulator.hpp"

namespace gripforce::cli::sim {

inline constexpr std::size_t kFramesPerCycle = drv::kMotorCount + 1;  ///< 4 motor frames + 1 sensor frame
/// Bus time of one classic 8-byte frame at 1 Mbit/s (≈111 bits + stuffing): the frames of a cycle follow
/// each other at this spacing, motors 0..3 then the sensor [µs].
inline constexpr std::int64_t kFrameSpacingUs = 125;
static_assert(kFramesPerCycle * kFrameSpacingUs < 1000, "a cycle's frames must fit in its 1 ms");
/// Default log start time: 2023-11-14T22:13:20Z, fixed so that a seed gives identical bytes [µs since epoch].
inline constexpr std::int64_t kDefaultStartTimeUs = 1'700'000'000'000'000;

struct RecordingOptions {
  std::string log_path;                  ///< candump log; the truth goes to log_path + ".truth.csv"
  std::string interface_name = "vcan0";  ///< interface name written on every log line
  std::int64_t start_time_us = kDefaultStartTimeUs;  ///< timestamp of cycle 0's first frame [µs since epoch]
};

struct RecordingStats {
  std::uint64_t cycles = 0;
  std::uint64_t frames = 0;
  std::array<double, 2> max_true_force_n{};  ///< largest noise-free force, left, right [N]
  int substeps = 0;                          ///< RK4 steps per cycle used (Simulator::effectiveSubsteps)
};

/// The five frames of one cycle (motor 0..3, sensor), timestamped start + cycle·1 ms + i·kFrameSpacingUs.
/// Returns false if a value saturated its protocol field (the caller must not write a clipped recording).
[[nodiscard]] bool encodeCycle(const SimSample& sample, const drv::Codec& codec, std::int64_t start_time_us,
                               std::array<drv::CanFrame, kFramesPerCycle>& frames);

/// Truth CSV path of a log.
[[nodiscard]] std::string truthPath(const std::string& log_path);

/// Simulates `config` and writes both files. On failure returns false and sets error (file, reason).
[[nodiscard]] bool writeRecording(const SimConfig& config, const RecordingOptions& options,
                                  RecordingStats& stats, std::string& error);

}  // namespace gripforce::cli::sim
