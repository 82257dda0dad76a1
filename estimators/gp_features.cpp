// SPDX-License-Identifier: MIT
#include "estimators/gp_features.hpp"

namespace gripforce::est {

GpFeatureBuilder::GpFeatureBuilder(const GpFeatureConfig& config)
    : config_(config),
      velocity_{VelocityFilter(config.velocity), VelocityFilter(config.velocity)},
      rest_{RestInputOperator(config.rest_input, config.rest_travel_rad),
            RestInputOperator(config.rest_input, config.rest_travel_rad)} {}

const char* toString(RestInput r) {
  switch (r) {
    case RestInput::kNone:
      return "none";
    case RestInput::kTravelTorque:
      return "torque";
    case RestInput::kPlay:
      return "play";
  }
  return "?";
}

bool parseRestInput(const std::string& name, RestInput& out) {
  if (name == "torque") {
    out = RestInput::kTravelTorque;
  } else if (name == "play") {
    out = RestInput::kPlay;
  } else {
    return false;
  }
  return true;
}

void GpFeatureBuilder::reset() {
  for (auto& f : velocity_) f.reset();
  for (auto& r : rest_) r.reset();
}

void GpFeatureBuilder::skip(double dt_s) noexcept {
  if (config_.kind != EstimatorKind::kGp3) return;
  for (auto& f : velocity_) f.predictOnly(f.stepsIn(dt_s));
}

void GpFeatureBuilder::build(const CycleInput& in, std::array<GpVector, kJaws>& out) noexcept {
  const double q_wrist_rad = in.position_rad[config_.instrument.wrist_motor % kMotors];
  for (std::size_t j = 0; j < kJaws; ++j) {
    const std::size_t motor = config_.instrument.jaw_motor[j] % kMotors;
    const double q_m_rad = in.position_rad[motor];
    GpVector& x = out[j];
    x.fill(0.0);
    std::size_t d = 0;
    x[d++] = config_.coupling_compensation ? q_m_rad - config_.coupling_rad_rad[j] * q_wrist_rad : q_m_rad;
    x[d++] = in.torque_nm[motor];
    // The filter sees the raw motor position: q̇_m of the paper, independent of the coupling option.
    if (config_.kind == EstimatorKind::kGp3)
      x[d++] = velocity_[j].update(q_m_rad, velocity_[j].stepsIn(in.dt_s));
    if (config_.wrist_input) x[d++] = q_wrist_rad;
    // The rest input sees the raw motor position too: the motor's own travel across its friction band.
    // d < kGpMaxDims unless the config is one training and the loader refuse (!fitsMaxDims()).
    if (config_.rest_input != RestInput::kNone && d < kGpMaxDims)
      x[d++] = rest_[j].update(q_m_rad, in.torque_nm[motor]);
  }
}

}  // namespace gripforce::est
