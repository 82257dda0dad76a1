// SPDX-License-Identifier: MIT
#include "daemon/cycle_processor.hpp"

#include <cmath>

namespace gripforce::daemon::rt {
namespace {
est::EstimatorKind protocolId(const est::Estimator* e) {
  return e == nullptr ? est::EstimatorKind::kNone : e->kind();
}
}  // namespace

CycleProcessor::CycleProcessor(const drv::Codec& codec, double control_period_s)
    : codec_(codec), period_s_(control_period_s) {}

void CycleProcessor::setEstimator(est::Estimator* estimator) noexcept {
  estimator_ = estimator;
  reset();
}

void CycleProcessor::reset() noexcept {
  last_good_ = est::CycleOutput{};
  if (estimator_ != nullptr) estimator_->reset();
}

const est::CycleOutput& CycleProcessor::process(CycleEvent event, const MotorCycle& cycle,
                                                bool overran_previous, double latency_us,
                                                ForceFrames& frames) noexcept {
  // Time since the previous emitted cycle: whole cycles that never arrived count too.
  const double dt_s = period_s_ * (1.0 + cycle.skipped_before);

  if (estimator_ == nullptr) {
    for (auto& j : out_) j = est::JawEstimate{0.0, -1.0, est::est_flags::kDegraded};
  } else if (event == CycleEvent::kComplete) {
    est::CycleInput in;
    for (std::size_t i = 0; i < est::kMotors; ++i) {
      in.position_rad[i] = cycle.motor[i].position_rad;
      in.torque_nm[i] = cycle.motor[i].torque_nm;
    }
    in.dt_s = dt_s;
    const auto status = cycle.status();
    for (std::size_t j = 0; j < est::kJaws; ++j)
      in.jaw_inputs_ready[j] = drv::jawInputsReady(status, codec_.config().instrument, j);
    estimator_->step(in, out_);
    for (auto& j : out_) {
      // A non-finite estimate is never sent as valid, whatever the estimator said.
      if (!std::isfinite(j.force_n))
        j.flags = static_cast<std::uint8_t>((j.flags & ~est::est_flags::kValid) | est::est_flags::kDegraded);
    }
    for (std::size_t j = 0; j < est::kJaws; ++j) {
      if (!in.jaw_inputs_ready[j]) {
        out_[j].flags =
            static_cast<std::uint8_t>((out_[j].flags & ~est::est_flags::kValid) | est::est_flags::kDegraded);
      }
    }
    last_good_ = out_;
  } else {
    // Stale, incomplete or inconsistent: filters predict only; the output holds the last good force and is
    // never valid.
    const est::JawFlags raised = estimator_->skip(dt_s);
    const std::uint8_t why =
        event == CycleEvent::kInconsistent
            ? static_cast<std::uint8_t>(est::est_flags::kStale | est::est_flags::kInconsistent)
            : est::est_flags::kStale;
    out_ = last_good_;
    for (std::size_t j = 0; j < est::kJaws; ++j) {
      out_[j].flags = static_cast<std::uint8_t>((raised[j] | out_[j].flags | why) & ~est::est_flags::kValid);
    }
  }

  const est::EstimatorKind id = protocolId(estimator_);
  for (std::size_t j = 0; j < drv::kJawCount; ++j) {
    drv::ForceEstimate fe;
    fe.force_n = out_[j].force_n;
    fe.sigma_n = out_[j].sigma_n;
    fe.sequence = cycle.sequence;
    fe.flags = static_cast<std::uint8_t>(out_[j].flags | (overran_previous ? drv::force_flags::kOverrun : 0));
    fe.estimator = id;
    fe.latency_us = latency_us;
    // The flags as sent, including a saturation clamp.
    (void)codec_.encodeForce(static_cast<drv::Jaw>(j), fe, frames[j], out_[j].flags);
  }
  return out_;
}

}  // namespace gripforce::daemon::rt
