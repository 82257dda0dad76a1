// SPDX-License-Identifier: MIT
#pragma once
// GP training sets from recordings: the run-time feature builder over the complete cycles of each recording
// in log order (so GP3's velocity filter sees what it will see at run time, restarted at the start of every
// recording), the measured force as target, decimation, pooling of several recordings, and the coupling fit.
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "drivers/protocol.hpp"
#include "estimators/gp_model.hpp"
#include "tools/log_cycles.hpp"

namespace gripforce::cli {

struct GpDataset {
  std::size_t dims = 0;
  std::array<std::vector<double>, est::kJaws> inputs;   ///< per jaw, N×D raw inputs
  std::array<std::vector<double>, est::kJaws> targets;  ///< per jaw, N measured forces [N]
  std::vector<std::uint32_t> source;                    ///< per point, index of its recording (pooled sets)
  std::size_t cycles_used = 0;                          ///< complete cycles fed to the feature builder
  std::size_t cycles_skipped = 0;  ///< incomplete cycles (the builder skipped them as the daemon would)
  std::size_t labelled = 0;        ///< complete cycles with a measured force, before decimation

  [[nodiscard]] std::size_t size() const { return targets[0].size(); }
};

/// Every `decimate`-th labelled complete cycle (decimate ≥ 1) with its features and measured force; every
/// point's `source` is `source_index`.
[[nodiscard]] GpDataset buildGpDataset(const Recording& rec, const est::GpFeatureConfig& features,
                                       std::size_t decimate, std::uint32_t source_index = 0);

/// Appends `part` to `pooled` (points, sources and counters); throws std::invalid_argument if their input
/// dimensions differ.
void appendGpDataset(GpDataset& pooled, const GpDataset& part);

/// The pooled training set of several recordings: each one built on its own (buildGpDataset: its own feature
/// builder, so no velocity-filter state and no time gap carries over from the previous recording, and its own
/// decimation phase), `source` = its index in `recs`, then appended in order.
[[nodiscard]] GpDataset buildGpDataset(std::span<const Recording> recs, const est::GpFeatureConfig& features,
                                       std::size_t decimate);

/// Least-squares coupling c per jaw (jaw motor position on wrist motor position) over the complete cycles of
/// all recordings together (as if they were one log).
[[nodiscard]] std::array<double, est::kJaws> fitCouplingFromRecordings(std::span<const Recording> recs,
                                                                       const est::GpFeatureConfig& features);

/// The largest relative difference of a training log's median cycle period from the first log's: the model
/// stores one velocity-filter period, and the default decimation assumes one rate.
inline constexpr double kMaxCyclePeriodMismatch = 0.01;

/// The training logs of `gripforce train`, read and paired in order.
struct TrainingLogs {
  std::vector<Recording> recordings;  ///< one per path, in the order given
  double period_s = 0.0;              ///< median cycle period of the first log [s]
};

/// Reads every log (loadRecording). Throws std::runtime_error naming the file if it cannot be read or is
/// malformed, has fewer than 2 complete cycles with a force-sensor frame, or its median cycle period differs
/// from the first log's by more than kMaxCyclePeriodMismatch.
/// "" if the recording has no frames of IDs outside the protocol map, else a hint for an error message: how
/// many frames were read, which unknown IDs they carry and which IDs the map expects (a log recorded with a
/// site's own map and read without it).
[[nodiscard]] std::string protocolMismatchHint(const Recording& rec, const drv::ProtocolConfig& protocol);

[[nodiscard]] TrainingLogs loadTrainingLogs(const std::vector<std::string>& paths,
                                            const drv::ProtocolConfig& protocol = {});

}  // namespace gripforce::cli
