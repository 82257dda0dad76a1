// SPDX-License-Identifier: MIT
#include "estimators/velocity_filter.hpp"

namespace gripforce::est {

VelocityFilter::VelocityFilter(const VelocityFilterConfig& config) {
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
}

double VelocityFilter::update(double position_rad) {
  if (!initialised_) {
    // Position known to σ_z; velocity unknown, so a wide prior that the first few samples overwrite.
    x_ << position_rad, 0.0;
    p_ << r_, 0.0, 0.0, 1e2;
    initialised_ = true;
    return x_(1);
  }
  predictState();
  predictCovariance();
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
