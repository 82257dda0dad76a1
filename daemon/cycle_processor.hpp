// SPDX-License-Identifier: MIT
#pragma once
// Turns one emitted motor cycle into the two force frames of that cycle: the estimator step (or predict-only
// skip for a stale cycle), the flags, and the encoding. Real-time: no allocation, no system calls.
// Shared by the daemon's loop and by offline replay (`gripforce eval`, tests), so the daemon's forces equal
// the offline estimator's bit for bit on the same log.
#include <array>
#include <cstdint>

#include "daemon/cycle_assembler.hpp"
#include "drivers/protocol.hpp"
#include "estimators/estimator.hpp"

namespace gripforce::daemon::rt {

using ForceFrames = std::array<drv::CanFrame, drv::kJawCount>;

class CycleProcessor {
 public:
  CycleProcessor(const drv::Codec& codec, double control_period_s);

  /// The estimator to run; nullptr = none (outputs are degraded and never valid). Call between cycles only.
  void setEstimator(est::Estimator* estimator) noexcept;
  [[nodiscard]] est::Estimator* estimator() const noexcept { return estimator_; }

  /// One cycle: step (complete) or skip (stale or inconsistent), then encode both jaws' frames.
  /// overran_previous sets flag bit5; latency_us is the latency field (the loop re-stamps it at send time,
  /// drv::Codec::setForceLatency). Returns the estimate as sent (flags included).
  const est::CycleOutput& process(CycleEvent event, const MotorCycle& cycle, bool overran_previous,
                                  double latency_us, ForceFrames& frames) noexcept;

  void reset() noexcept;

 private:
  const drv::Codec& codec_;
  double period_s_;
  est::Estimator* estimator_ = nullptr;
  est::CycleOutput last_good_{};  ///< held on stale cycles
  est::CycleOutput out_{};
};

}  // namespace gripforce::daemon::rt
