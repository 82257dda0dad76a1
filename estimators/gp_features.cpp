// SPDX-License-Identifier: MIT
#include "estimators/gp_features.hpp"

namespace gripforce::est {

GpFeatureBuilder::GpFeatureBuilder(const GpFeatureConfig& config)
    : config_(config),
      layout_(config.layout()),
      velocity_{VelocityFilter(config.velocity), VelocityFilter(config.velocity)},
      rest_{RestInputOperator(config.rest_input, config.rest_travel_rad),
            RestInputOperator(config.rest_input, config.rest_travel_rad)} {}

const char* inputName(GpInput input, bool coupling_compensation) {
  switch (input) {
    case GpInput::kPosition:
      return coupling_compensation ? "q_m_minus_c_q_wrist_rad" : "q_m_rad";
    case GpInput::kTorque:
      return "tau_nm";
    case GpInput::kVelocity:
      return "qdot_m_rad_s";
    case GpInput::kWrist:
      return "q_wrist_rad";
    case GpInput::kRestTorque:
      return "rest_torque_nm";
    case GpInput::kRestPlay:
      return "rest_play_rad";
  }
  return "?";
}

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
    // Entries past kGpMaxDims exist only in a config that training and the loader refuse (!fitsMaxDims()).
    for (std::size_t d = 0; d < layout_.dims && d < kGpMaxDims; ++d) {
      switch (layout_.input[d]) {
        case GpInput::kPosition:
          x[d] =
              config_.coupling_compensation ? q_m_rad - config_.coupling_rad_rad[j] * q_wrist_rad : q_m_rad;
          break;
        case GpInput::kTorque:
          x[d] = in.torque_nm[motor];
          break;
        case GpInput::kVelocity:
          // The filter sees the raw motor position: q̇_m of the paper, independent of the coupling option.
          x[d] = velocity_[j].update(q_m_rad, velocity_[j].stepsIn(in.dt_s));
          break;
        case GpInput::kWrist:
          x[d] = q_wrist_rad;
          break;
        case GpInput::kRestTorque:
        case GpInput::kRestPlay:
          // The raw motor position too: the motor's own travel across its friction band.
          x[d] = rest_[j].update(q_m_rad, in.torque_nm[motor]);
          break;
      }
    }
  }
}

}  // namespace gripforce::est
