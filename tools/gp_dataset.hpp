// SPDX-License-Identifier: MIT
#pragma once
// GP training sets from a recording: the run-time feature builder over the complete cycles in log order
// (so GP3's velocity filter sees what it will see at run time), the measured force as target, decimation,
// and the coupling fit.
#include <array>
#include <cstddef>
#include <vector>

#include "estimators/gp_model.hpp"
#include "tools/recording.hpp"

namespace gripforce::cli {

struct GpDataset {
  std::size_t dims = 0;
  std::array<std::vector<double>, est::kJaws> inputs;   ///< per jaw, N×D raw inputs
  std::array<std::vector<double>, est::kJaws> targets;  ///< per jaw, N measured forces [N]
  std::size_t cycles_used = 0;                          ///< complete cycles fed to the feature builder
  std::size_t cycles_skipped = 0;  ///< incomplete cycles (the builder skipped them as the daemon would)
  std::size_t labelled = 0;        ///< complete cycles with a measured force, before decimation

  [[nodiscard]] std::size_t size() const { return targets[0].size(); }
};

/// Every `decimate`-th labelled complete cycle (decimate ≥ 1) with its features and measured force.
[[nodiscard]] GpDataset buildGpDataset(const Recording& rec, const est::GpFeatureConfig& features,
                                       std::size_t decimate);

/// Least-squares coupling c per jaw (jaw motor position on wrist motor position) over the complete cycles.
[[nodiscard]] std::array<double, est::kJaws> fitCouplingFromRecording(const Recording& rec,
                                                                      const est::GpFeatureConfig& features);

}  // namespace gripforce::cli
