// SPDX-License-Identifier: MIT
#include "estimators/session_offset.hpp"

#include <Eigen/Cholesky>
#include <cmath>
#include <cstdio>
#include <utility>

namespace gripforce::est {

const char* toString(SessionOffsetMode mode) {
  switch (mode) {
    case SessionOffsetMode::kOff:
      return "off";
    case SessionOffsetMode::kFixed:
      return "fixed";
    case SessionOffsetMode::kStartup:
      return "startup";
  }
  return "?";
}

const char* toString(FreeMotionFitStatus status) {
  switch (status) {
    case FreeMotionFitStatus::kOk:
      return "ok";
    case FreeMotionFitStatus::kTooFewForward:
      return "too few moving cycles forward";
    case FreeMotionFitStatus::kTooFewBackward:
      return "too few moving cycles backward";
    case FreeMotionFitStatus::kSingular:
      return "friction terms not separable (singular fit)";
    case FreeMotionFitStatus::kPoorFit:
      return "residual above max_residual_rms_nm: not free motion (jaw gripping?)";
    case FreeMotionFitStatus::kTooLarge:
      return "offset larger than max_offset_nm";
  }
  return "?";
}

const char* toString(SessionOffsetState state) {
  switch (state) {
    case SessionOffsetState::kOff:
      return "off";
    case SessionOffsetState::kFixed:
      return "fixed";
    case SessionOffsetState::kCalibrating:
      return "calibrating";
    case SessionOffsetState::kCalibrated:
      return "calibrated";
    case SessionOffsetState::kFailed:
      return "failed";
  }
  return "?";
}

std::string validateSessionOffsetConfig(const SessionOffsetConfig& c) {
  std::string why;
  forEachSessionOffsetNumber(c, [&why](const char* key, const double& v, double lo, double hi) {
    if (why.empty() && !(v >= lo && v <= hi))
      why = std::string(key) + " = " + std::to_string(v) + " is outside [" + std::to_string(lo) + ", " +
            std::to_string(hi) + "]";
  });
  if (why.empty() && !(c.min_cycles_per_direction >= 10 && c.min_cycles_per_direction <= 10'000'000))
    why = "min_cycles_per_direction = " + std::to_string(c.min_cycles_per_direction) +
          " is outside [10, 10000000]";
  if (why.empty() && c.mode == SessionOffsetMode::kStartup && c.min_speed_rad_s < c.coulomb_speed_rad_s)
    why = "min_speed_rad_s must be at least coulomb_speed_rad_s (fitted cycles are past the friction sign)";
  return why;
}

// ---------------------------------------------------------------------------------------------------------
// FreeMotionFit

FreeMotionFit::FreeMotionFit(const SessionOffsetConfig& config)
    : min_speed_rad_s_(config.min_speed_rad_s),
      coulomb_speed_rad_s_(config.coulomb_speed_rad_s),
      min_cycles_(config.min_cycles_per_direction),
      max_residual_rms_nm_(config.max_residual_rms_nm) {}

void FreeMotionFit::reset() noexcept {
  a_.setZero();
  b_.setZero();
  tt_ = 0.0;
  forward_ = backward_ = 0;
}

void FreeMotionFit::add(double velocity_rad_s, double torque_nm) noexcept {
  if (!std::isfinite(velocity_rad_s) || !std::isfinite(torque_nm)) return;
  // At rest the torque lies anywhere in the stiction band: it says nothing about c.
  if (std::abs(velocity_rad_s) < min_speed_rad_s_) return;
  const Vector phi(1.0, std::tanh(velocity_rad_s / coulomb_speed_rad_s_), velocity_rad_s);
  a_.noalias() += phi * phi.transpose();
  b_.noalias() += phi * torque_nm;
  tt_ += torque_nm * torque_nm;
  ++(velocity_rad_s > 0.0 ? forward_ : backward_);
}

void FreeMotionFit::merge(const FreeMotionFit& other) noexcept {
  a_ += other.a_;
  b_ += other.b_;
  tt_ += other.tt_;
  forward_ += other.forward_;
  backward_ += other.backward_;
}

FreeMotionFit::Result FreeMotionFit::solve() const noexcept {
  Result r;
  r.forward_cycles = forward_;
  r.backward_cycles = backward_;
  if (forward_ < min_cycles_) {
    r.status = FreeMotionFitStatus::kTooFewForward;
    return r;
  }
  if (backward_ < min_cycles_) {
    r.status = FreeMotionFitStatus::kTooFewBackward;
    return r;
  }
  const Eigen::LDLT<Matrix> ldlt(a_);
  if (ldlt.info() != Eigen::Success || !(ldlt.rcond() > 1e-12)) {
    r.status = FreeMotionFitStatus::kSingular;
    return r;
  }
  const Vector x = ldlt.solve(b_);
  const auto n = static_cast<double>(forward_ + backward_);
  // Σ(τ − φᵀx)² = Στ² − 2xᵀΣφτ + xᵀ(Σφφᵀ)x.
  const double ssr = std::max(0.0, tt_ - 2.0 * x.dot(b_) + x.dot(a_ * x));
  const double var = ssr / (n - kTerms);
  const double inv00 = ldlt.solve(Vector::UnitX())(0);
  r.offset_nm = x(0);
  r.coulomb_nm = x(1);
  r.viscous_nm_s = x(2);
  r.residual_rms_nm = std::sqrt(ssr / n);
  r.offset_se_nm = std::sqrt(std::max(0.0, var * inv00));
  r.status =
      r.residual_rms_nm <= max_residual_rms_nm_ ? FreeMotionFitStatus::kOk : FreeMotionFitStatus::kPoorFit;
  return r;
}

std::string describe(const SessionOffsetStatus& status) {
  std::string out;
  for (std::size_t j = 0; j < kJaws; ++j) {
    char buf[200];
    const FreeMotionFit::Result& r = status.fit[j];
    switch (status.state[j]) {
      case SessionOffsetState::kCalibrated:
        std::snprintf(buf, sizeof buf, "calibrated, offset %+.5f N m (c %+.5f +- %.5f N m)",
                      status.offset_nm[j], r.offset_nm, r.offset_se_nm);
        break;
      case SessionOffsetState::kFailed:
        std::snprintf(buf, sizeof buf,
                      "failed: %s (residual RMS %.5f N m, %lld/%lld moving cycles): never valid",
                      toString(r.status), r.residual_rms_nm, static_cast<long long>(r.forward_cycles),
                      static_cast<long long>(r.backward_cycles));
        break;
      case SessionOffsetState::kFixed:
        std::snprintf(buf, sizeof buf, "fixed offset %+.5f N m", status.offset_nm[j]);
        break;
      default:
        std::snprintf(buf, sizeof buf, "%s", toString(status.state[j]));
    }
    out += std::string(j == 0 ? "left " : "; right ") + buf;
  }
  return out;
}

// ---------------------------------------------------------------------------------------------------------
// SessionOffsetEstimator

VelocityFilterConfig freeMotionVelocityConfig(double control_period_s) {
  VelocityFilterConfig v;  // the filter GP3 runs on, at the control period
  v.sample_period_s = control_period_s;
  return v;
}

void addFreeMotionCycle(VelocityFilter& velocity, FreeMotionFit& fit, double position_rad, double torque_nm,
                        double dt_s) noexcept {
  fit.add(velocity.update(position_rad, velocity.stepsIn(dt_s)), torque_nm);
}

SessionOffsetEstimator::SessionOffsetEstimator(std::unique_ptr<Estimator> inner,
                                               const SessionOffsetConfig& config,
                                               const InstrumentMap& instrument, double control_period_s)
    : inner_(std::move(inner)),
      config_(config),
      instrument_(instrument),
      control_period_s_(control_period_s) {
  reset();
}

void SessionOffsetEstimator::reset() {
  inner_->reset();
  status_.window_elapsed_s = 0.0;
  for (std::size_t j = 0; j < kJaws; ++j) {
    status_.window_velocity[j] = VelocityFilter(freeMotionVelocityConfig(control_period_s_));
    status_.window_fit[j] = FreeMotionFit(config_);
    status_.fit[j] = FreeMotionFit::Result{};
    switch (config_.mode) {
      case SessionOffsetMode::kOff:
        status_.state[j] = SessionOffsetState::kOff;
        status_.offset_nm[j] = 0.0;
        break;
      case SessionOffsetMode::kFixed:
        status_.state[j] = SessionOffsetState::kFixed;
        status_.offset_nm[j] = config_.torque_offset_nm[j];
        break;
      case SessionOffsetMode::kStartup:
        status_.state[j] = SessionOffsetState::kCalibrating;
        status_.offset_nm[j] = 0.0;
        break;
    }
  }
}

void SessionOffsetEstimator::step(const CycleInput& in, CycleOutput& out) noexcept {
  CycleInput corrected = in;
  for (std::size_t j = 0; j < kJaws; ++j)
    corrected.torque_nm[instrument_.jaw_motor[j]] -= status_.offset_nm[j];
  inner_->step(corrected, out);

  bool calibrating = false;
  for (std::size_t j = 0; j < kJaws; ++j) {
    if (status_.state[j] != SessionOffsetState::kCalibrating) continue;
    calibrating = true;
    const std::size_t m = instrument_.jaw_motor[j];
    // A drive that is faulted or not enabled says nothing about this session's friction.
    if (in.jaw_inputs_ready[j])
      addFreeMotionCycle(status_.window_velocity[j], status_.window_fit[j], in.position_rad[m],
                         in.torque_nm[m], in.dt_s);
    else
      status_.window_velocity[j].predictOnly(status_.window_velocity[j].stepsIn(in.dt_s));
  }
  for (std::size_t j = 0; j < kJaws; ++j) {
    const SessionOffsetState s = status_.state[j];
    if (s == SessionOffsetState::kCalibrating || s == SessionOffsetState::kFailed)
      out[j].flags =
          static_cast<std::uint8_t>((out[j].flags | est_flags::kUncalibrated) & ~est_flags::kValid);
  }
  if (calibrating) {
    if (std::isfinite(in.dt_s) && in.dt_s > 0.0) status_.window_elapsed_s += in.dt_s;
    if (status_.window_elapsed_s >= config_.window_s) finishCalibration();
  }
}

JawFlags SessionOffsetEstimator::skip(double dt_s) noexcept {
  JawFlags flags = inner_->skip(dt_s);
  for (std::size_t j = 0; j < kJaws; ++j) {
    const SessionOffsetState s = status_.state[j];
    if (s == SessionOffsetState::kCalibrating)
      status_.window_velocity[j].predictOnly(status_.window_velocity[j].stepsIn(dt_s));
    if (s == SessionOffsetState::kCalibrating || s == SessionOffsetState::kFailed)
      flags[j] = static_cast<std::uint8_t>(flags[j] | est_flags::kUncalibrated);
  }
  // A lost cycle is time of the window too; the window closes at the next step.
  if (std::isfinite(dt_s) && dt_s > 0.0) status_.window_elapsed_s += dt_s;
  return flags;
}

void SessionOffsetEstimator::finishCalibration() noexcept {
  for (std::size_t j = 0; j < kJaws; ++j) {
    if (status_.state[j] != SessionOffsetState::kCalibrating) continue;
    FreeMotionFit::Result r = status_.window_fit[j].solve();
    const double delta_nm = r.offset_nm - config_.reference_offset_nm[j];
    if (r.status == FreeMotionFitStatus::kOk && !(std::abs(delta_nm) <= config_.max_offset_nm))
      r.status = FreeMotionFitStatus::kTooLarge;
    status_.fit[j] = r;
    if (r.status == FreeMotionFitStatus::kOk) {
      status_.state[j] = SessionOffsetState::kCalibrated;
      status_.offset_nm[j] = delta_nm;
    } else {
      status_.state[j] = SessionOffsetState::kFailed;
    }
  }
  // The inner filters saw uncorrected torque during the window: they restart on corrected torque.
  inner_->reset();
}

void SessionOffsetEstimator::continueSession(const SessionOffsetStatus& previous) noexcept {
  if (config_.mode != SessionOffsetMode::kStartup) return;
  bool startup = false;
  for (const SessionOffsetState s : previous.state)
    startup = startup || s == SessionOffsetState::kCalibrating || s == SessionOffsetState::kCalibrated ||
              s == SessionOffsetState::kFailed;
  if (!startup) return;  // the previous one ran no start-up calibration: this one starts its own window
  // The whole session state, a running window included (its time, sums and filters): one reload, one run.
  status_ = previous;
}

}  // namespace gripforce::est
