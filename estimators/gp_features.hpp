// SPDX-License-Identifier: MIT
#pragma once
// The GP input vector of each jaw, built from one cycle of motor feedback. Training and run time use this
// same code, so the model sees at run time exactly the inputs it was trained on.
//   x = ( q_m − c·q_wrist   (c = 0 unless coupling compensation)   [rad]
//         Γ                 jaw motor torque                        [N·m]
//         q̇_m               (GP3) VelocityFilter on q_m             [rad/s]
//         q_wrist           (optional) wrist motor position         [rad] )
#include <array>

#include "estimators/estimator.hpp"
#include "estimators/gp_model.hpp"
#include "estimators/velocity_filter.hpp"

namespace gripforce::est {

class GpFeatureBuilder {
 public:
  explicit GpFeatureBuilder(const GpFeatureConfig& config = {});

  [[nodiscard]] const GpFeatureConfig& config() const { return config_; }
  [[nodiscard]] std::size_t dims() const { return config_.dims(); }

  /// Forget the velocity filters' history.
  void reset();

  /// Inputs of both jaws for one complete cycle (advances GP3's velocity filters by in.dt_s, so lost cycles
  /// are predicted over, not taken as one period). Real-time safe.
  void build(const CycleInput& in, std::array<GpVector, kJaws>& out) noexcept;

  /// A cycle whose inputs never arrived (dt_s since the previous one): GP3's filters predict only.
  void skip(double dt_s) noexcept;

 private:
  GpFeatureConfig config_;
  std::array<VelocityFilter, kJaws> velocity_;
};

}  // namespace gripforce::est
