// SPDX-License-Identifier: MIT
#pragma once
// Causal constant-velocity Kalman filter on a sampled position, used to give GP3 and the daemon a motor
// velocity. The same code runs in training and at run time, so the velocity the GP was trained on is the one
// it sees.
//
// State x = [q, q̇]ᵀ, discrete white-noise-acceleration model (Bar-Shalom, "Estimation with Applications to
// Tracking and Navigation", §6.3.2):
//   x_k = F x_{k-1} + w,  F = [1 dt; 0 1],  Q = σ_a² [dt⁴/4 dt³/2; dt³/2 dt²]
//   z_k = H x_k + v,      H = [1 0],        R = σ_z²
// Fixed-size Eigen types: no heap allocation anywhere.
#include <Eigen/Core>

namespace gripforce::est {

struct VelocityFilterConfig {
  double sample_period_s = 1e-3;     ///< time between samples [s]
  double accel_noise_rad_s2 = 50.0;  ///< σ_a, white acceleration noise density of the motion [rad/s²]
  double position_noise_rad = 2e-4;  ///< σ_z, position measurement noise (≈ encoder quantum / √12) [rad]
};

class VelocityFilter {
 public:
  using State = Eigen::Vector2d;
  using Covariance = Eigen::Matrix2d;

  VelocityFilter() : VelocityFilter(VelocityFilterConfig{}) {}
  explicit VelocityFilter(const VelocityFilterConfig& config);

  /// Forget the history; the next update() initialises the position from its measurement.
  void reset();

  /// Longest gap bridged by prediction [sample periods]; after a longer one the filter restarts.
  static constexpr int kMaxGapSteps = 100;

  /// Sample periods in dt_s: round(dt_s / sample period), at least 1 (also for a non-finite dt_s).
  [[nodiscard]] int stepsIn(double dt_s) const noexcept;

  /// `steps` predictions (the samples in between were lost: one period each) and one fusion of the new
  /// position sample [rad]; returns the filtered velocity [rad/s]. A gap over kMaxGapSteps restarts the
  /// filter.
  double update(double position_rad, int steps = 1);

  /// `steps` predictions without a measurement (a cycle that never arrived); a no-op before the first sample.
  void predictOnly(int steps);

  [[nodiscard]] double position_rad() const { return x_(0); }
  [[nodiscard]] double velocity_rad_s() const { return x_(1); }
  [[nodiscard]] const Covariance& covariance() const { return p_; }
  [[nodiscard]] bool initialised() const { return initialised_; }

 private:
  void predictState();
  void predictCovariance();
  void fusePosition(double position_rad);

  double period_s_;        ///< sample period [s]
  int pending_steps_ = 0;  ///< predictions owed by predictOnly() since the last fusion
  Eigen::Matrix2d f_;      ///< state transition
  Eigen::Matrix2d q_;      ///< process noise covariance
  double r_;               ///< measurement noise variance [rad²]
  State x_;                ///< [q rad, q̇ rad/s]
  Covariance p_;           ///< state covariance
  bool initialised_ = false;
};

}  // namespace gripforce::est
