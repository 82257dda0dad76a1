// SPDX-License-Identifier: MIT
#include "estimators/velocity_filter.hpp"

#include <algorithm>
#include <cmath>

namespace gripforce::est {

VelocityFilter::VelocityFilter(const VelocityFilterConfig& config) : period_s_(config.sample_period_s) {
  const double dt = config.sample_period_s;
  const double sa2 = config.accel_noise_rad_s2 * config.accel_noise_rad_s2;
  f_ << 1.0, dt, 0.0, 1.0;
  q_ << sa2 * dt * dt * dt * dt / 4.0, sa2 * dt * dt * dt / 2.0, sa2 * dt * dt * dt / 2.0, sa2 * dt * dt;
  r_ = config.position_noise_rad * config.position_noise_rad;
  reset();
}

void VelocityFilter::reset() {
  x_.setZero();
  p_.setZero();
  initialised_ = false;
  pending_steps_ = 0;
}

int VelocityFilter::stepsIn(double dt_s) const noexcept {
  if (!std::isfinite(dt_s) || !(period_s_ > 0.0)) return 1;
  const double n = std::round(dt_s / period_s_);
  if (n < 1.0) return 1;
  return n > kMaxGapSteps + 1.0 ? kMaxGapSteps + 1 : static_cast<int>(n);
}

void VelocityFilter::predictOnly(int steps) {
  if (initialised_) pending_steps_ += std::max(steps, 0);
}

double VelocityFilter::update(double position_rad, int steps) {
  // Each lost sample is one prediction of the same discrete model, so a gap of n periods is F^n and the
  // n-fold accumulated Q, exactly as if the samples had arrived without information.
  const int total = pending_steps_ + std::max(steps, 1);
  pending_steps_ = 0;
  if (total > kMaxGapSteps) reset();
  if (!initialised_) {
    // Position known to σ_z; velocity unknown, so a wide prior that the first few samples overwrite.
    x_ << position_rad, 0.0;
    p_ << r_, 0.0, 0.0, 1e2;
    initialised_ = true;
    return x_(1);
  }
  for (int i = 0; i < total; ++i) {
    predictState();
    predictCovariance();
  }
  fusePosition(position_rad);
  return x_(1);
}

void VelocityFilter::predictState() { x_ = f_ * x_; }

void VelocityFilter::predictCovariance() { p_ = f_ * p_ * f_.transpose() + q_; }

void VelocityFilter::fusePosition(double position_rad) {
  // H = [1 0]: innovation variance S = P00 + R, gain K = P(:,0) / S (scalar fusion, no matrix inverse).
  const double innovation = position_rad - x_(0);
  const double s = p_(0, 0) + r_;
  const Eigen::Vector2d k = p_.col(0) / s;
  x_ += k * innovation;
  // Joseph form keeps P symmetric positive semi-definite under rounding.
  Eigen::Matrix2d ikh = Eigen::Matrix2d::Identity();
  ikh.col(0) -= k;
  p_ = ikh * p_ * ikh.transpose() + r_ * k * k.transpose();
}

}  // namespace gripforce::est
