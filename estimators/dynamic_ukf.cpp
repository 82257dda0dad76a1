// SPDX-License-Identifier: MIT
#include "estimators/dynamic_ukf.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "estimators/rk4.hpp"

namespace gripforce::est {

namespace {

using State = JawDynamics::State;
constexpr int kN = JawDynamics::kStateDim;

bool positiveFinite(double v) { return std::isfinite(v) && v > 0.0; }

std::string prefixed(const char* what, std::size_t j, const std::string& msg) {
  return std::string(what) + "[" + std::to_string(j) + "]." + msg;
}

std::string validateNoise(const JawNoiseConfig& n) {
  const std::pair<const char*, double> keys[] = {
      {"motor_pos_rw_rad_per_sqrt_s", n.motor_pos_rw_rad_per_sqrt_s},
      {"motor_vel_rw_rad_s_per_sqrt_s", n.motor_vel_rw_rad_s_per_sqrt_s},
      {"link_pos_rw_rad_per_sqrt_s", n.link_pos_rw_rad_per_sqrt_s},
      {"link_vel_rw_rad_s_per_sqrt_s", n.link_vel_rw_rad_s_per_sqrt_s},
      {"force_rw_n_per_sqrt_s", n.force_rw_n_per_sqrt_s},
      {"motor_pos_meas_rad", n.motor_pos_meas_rad},
      {"prior_motor_vel_rad_s", n.prior_motor_vel_rad_s},
      {"prior_link_pos_rad", n.prior_link_pos_rad},
      {"prior_link_vel_rad_s", n.prior_link_vel_rad_s},
      {"prior_force_n", n.prior_force_n},
  };
  for (const auto& [key, value] : keys) {
    if (!positiveFinite(value)) return std::string(key) + " must be > 0";
  }
  return {};
}

}  // namespace

std::string validateDynamicUkfConfig(const DynamicUkfConfig& c) {
  for (std::size_t j = 0; j < kJaws; ++j) {
    if (std::string m = validateJawModelParams(c.jaw[j]); !m.empty()) return prefixed("jaw", j, m);
    if (std::string m = validateNoise(c.noise[j]); !m.empty()) return prefixed("noise", j, m);
    if (!std::isfinite(c.wrist_motor_coupling[j]))
      return prefixed("wrist_motor_coupling", j, "must be finite");
    if (c.torque_sign[j] != 1.0 && c.torque_sign[j] != -1.0)
      return prefixed("torque_sign", j, "must be +1 or -1");
  }
  const BoundingFilterConfig& b = c.bounding;
  if (!positiveFinite(b.eta)) return "bounding.eta must be > 0";
  if (!(b.omega >= 0.0 && b.omega <= 1.0)) return "bounding.omega must be in [0, 1]";
  if (!(std::isfinite(b.torque_lowpass_s) && b.torque_lowpass_s >= 0.0))
    return "bounding.torque_lowpass_s must be >= 0";
  if (!positiveFinite(b.min_step_n)) return "bounding.min_step_n must be > 0";
  UnscentedWeights<kN> w;
  if (!w.compute(c.unscented)) return "unscented: alpha, kappa give n + lambda <= 0";
  if (!positiveFinite(c.max_dt_s)) return "max_dt_s must be > 0";
  if (!positiveFinite(c.max_abs_torque_nm)) return "max_abs_torque_nm must be > 0";
  return {};
}

DynamicUkf::DynamicUkf(const DynamicUkfConfig& config, const InstrumentMap& instrument)
    : config_(config), instrument_(instrument) {
  if (std::string m = validateDynamicUkfConfig(config); !m.empty())
    throw std::invalid_argument("dynamic UKF config: " + m);
  for (const std::uint8_t motor :
       {instrument.jaw_motor[0], instrument.jaw_motor[1], instrument.wrist_motor}) {
    if (motor >= kMotors) throw std::invalid_argument("dynamic UKF: motor index out of range");
  }
  for (std::size_t j = 0; j < kJaws; ++j) {
    Jaw& jaw = jaws_[j];
    jaw.model = JawDynamics(config.jaw[j]);
    if (jaw.ukf.configure(config.unscented) != UkfStatus::kOk)
      throw std::invalid_argument("dynamic UKF: unscented");
    const double r = config.noise[j].motor_pos_meas_rad;
    if (jaw.ukf.setMeasurementNoise(Covariance<1>::Constant(r * r)) != UkfStatus::kOk) {
      throw std::invalid_argument("dynamic UKF: noise[" + std::to_string(j) + "].motor_pos_meas_rad");
    }
  }
  reset();
}

void DynamicUkf::reset() {
  for (Jaw& jaw : jaws_) {
    jaw.initialised = false;
    jaw.force_n = 0.0;
    jaw.torque_lp_nm = 0.0;
    jaw.last_torque_nm = 0.0;
  }
}

double DynamicUkf::measuredMotor(std::size_t j, const CycleInput& in) const noexcept {
  // The jaw cable runs over the wrist idlers: c rad of jaw capstan per wrist-motor rad does not stretch it.
  return in.position_rad[instrument_.jaw_motor[j]] -
         config_.wrist_motor_coupling[j] * in.position_rad[instrument_.wrist_motor];
}

void DynamicUkf::initialise(std::size_t j, double z_rad, double torque_nm) noexcept {
  Jaw& jaw = jaws_[j];
  const JawModelParams& p = config_.jaw[j];
  const JawNoiseConfig& n = config_.noise[j];
  // Static guess: the motor torque is carried by the cable, Γ = r_m γ, γ = 2 k_e sinh Δ.
  const double stretch_m = std::asinh(torque_nm / (p.motor_radius_m * 2.0 * p.cable_stiffness_n_m));
  State x;
  x << z_rad, 0.0, (z_rad * p.motor_radius_m - stretch_m) / p.link_radius_m, 0.0, 0.0;
  Covariance<kN> p0 = Covariance<kN>::Zero();
  p0.diagonal() << n.motor_pos_meas_rad * n.motor_pos_meas_rad,
      n.prior_motor_vel_rad_s * n.prior_motor_vel_rad_s, n.prior_link_pos_rad * n.prior_link_pos_rad,
      n.prior_link_vel_rad_s * n.prior_link_vel_rad_s, n.prior_force_n * n.prior_force_n;
  // A diagonal with positive finite entries (validated) always factorises; the status is kOk.
  (void)jaw.ukf.reset(x, p0);
  jaw.torque_lp_nm = torque_nm;
  jaw.last_torque_nm = torque_nm;
  jaw.initialised = true;
}

UkfStatus DynamicUkf::predict(std::size_t j, double torque_nm, double dt_s) noexcept {
  Jaw& jaw = jaws_[j];
  const JawNoiseConfig& n = config_.noise[j];
  const double sdt = std::sqrt(dt_s);
  SquareRoot<kN> sq = SquareRoot<kN>::Zero();
  sq.diagonal() << n.motor_pos_rw_rad_per_sqrt_s * sdt, n.motor_vel_rw_rad_s_per_sqrt_s * sdt,
      n.link_pos_rw_rad_per_sqrt_s * sdt, n.link_vel_rw_rad_s_per_sqrt_s * sdt, n.force_rw_n_per_sqrt_s * sdt;
  jaw.ukf.setProcessNoiseSqrt(sq);
  // Sub-steps keep h ρ ≤ 2 inside RK4's real-axis stability limit of 2.79.
  const int substeps =
      std::clamp(static_cast<int>(std::ceil(dt_s * jaw.model.stiffnessRadius() / 2.0)), 1, kMaxSubsteps);
  jaw.stats.last_substeps = substeps;
  const JawDynamics& model = jaw.model;
  const auto ode = [&model, torque_nm](double, const State& s) -> State {
    return model.derivative(s, torque_nm);
  };
  return jaw.ukf.predict([&ode, dt_s, substeps](const State& x) -> State {
    return rk4Integrate<State>(ode, 0.0, x, dt_s, substeps);
  });
}

UkfStatus DynamicUkf::fuseMotorPosition(std::size_t j, double z_rad) noexcept {
  // H(x) = q_m (paper §III-A): linear, so the unscented update equals the Kalman update here.
  return jaws_[j].ukf.update([](const State& x) -> Vector<1> { return Vector<1>(x(JawDynamics::kMotorPos)); },
                             Vector<1>(z_rad));
}

bool DynamicUkf::boundForce(std::size_t j, double force_before_n, double torque_nm, double dt_s) noexcept {
  Jaw& jaw = jaws_[j];
  const BoundingFilterConfig& b = config_.bounding;
  const double u_before_n = jaw.model.staticForceOfTorque(jaw.torque_lp_nm);
  const double a = b.torque_lowpass_s > 0.0 ? dt_s / (b.torque_lowpass_s + dt_s) : 1.0;
  jaw.torque_lp_nm += a * (torque_nm - jaw.torque_lp_nm);
  if (!b.enabled) return false;
  const double bound_n = b.eta * (jaw.model.staticForceOfTorque(jaw.torque_lp_nm) - u_before_n);  // η Δu_t
  const double step_n = jaw.ukf.state()(JawDynamics::kForce) - force_before_n;                    // ẋ_t
  const double bounded_n = boundingFilterStep(step_n, bound_n, b.omega, b.min_step_n);
  if (bounded_n == step_n) return false;
  // Projection of the estimate onto the bound (the state, not just the output, so the filter does not
  // keep "stored" force the bound has removed).
  jaw.ukf.setStateComponent(JawDynamics::kForce, force_before_n + bounded_n);
  ++jaw.stats.bounded_steps;
  return true;
}

void DynamicUkf::output(std::size_t j, JawEstimate& out, std::uint8_t flags) const noexcept {
  const Jaw& jaw = jaws_[j];
  out.force_n = jaw.force_n;
  out.sigma_n = std::sqrt(jaw.ukf.variance(JawDynamics::kForce));
  out.flags = flags;
}

void DynamicUkf::step(const CycleInput& in, CycleOutput& out) noexcept {
  for (std::size_t j = 0; j < kJaws; ++j) {
    Jaw& jaw = jaws_[j];
    const double z = measuredMotor(j, in);
    const double torque = config_.torque_sign[j] * in.torque_nm[instrument_.jaw_motor[j]];
    if (!std::isfinite(z) || !(std::abs(torque) <= config_.max_abs_torque_nm) || !std::isfinite(in.dt_s) ||
        in.dt_s <= 0.0) {
      out[j] = JawEstimate{jaw.force_n, -1.0, est_flags::kDegraded};  // unusable input: hold, never valid
      continue;
    }
    if (!jaw.initialised || in.dt_s > config_.max_dt_s) {
      initialise(j, z, torque);
      jaw.force_n = jaw.ukf.state()(JawDynamics::kForce);
      output(j, out[j], est_flags::kValid);
      continue;
    }
    const double force_before = jaw.ukf.state()(JawDynamics::kForce);
    UkfStatus status = predict(j, torque, in.dt_s);
    if (status == UkfStatus::kOk) status = fuseMotorPosition(j, z);
    jaw.stats.last_status = status;
    if (status != UkfStatus::kOk) {
      // Reported through stats and the degraded flag; restart from this measurement, hold the last force.
      ++jaw.stats.failures;
      initialise(j, z, torque);
      out[j] = JawEstimate{jaw.force_n, -1.0, est_flags::kDegraded};
      continue;
    }
    ++jaw.stats.steps;
    std::uint8_t flags = est_flags::kValid;
    if (boundForce(j, force_before, torque, in.dt_s)) flags |= est_flags::kClamped;
    jaw.last_torque_nm = torque;
    jaw.force_n = jaw.ukf.state()(JawDynamics::kForce);
    output(j, out[j], flags);
  }
}

JawFlags DynamicUkf::skip(double dt_s) noexcept {
  JawFlags flags{};
  for (std::size_t j = 0; j < kJaws; ++j) {
    Jaw& jaw = jaws_[j];
    if (!jaw.initialised || !std::isfinite(dt_s) || dt_s <= 0.0 || dt_s > config_.max_dt_s) {
      jaw.initialised = false;  // too long a gap to predict across: restart at the next measurement
      continue;
    }
    const UkfStatus status = predict(j, jaw.last_torque_nm, dt_s);
    jaw.stats.last_status = status;
    if (status != UkfStatus::kOk) {
      ++jaw.stats.failures;
      jaw.initialised = false;
      flags[j] = est_flags::kDegraded;
      continue;
    }
    jaw.force_n = jaw.ukf.state()(JawDynamics::kForce);
  }
  return flags;
}

}  // namespace gripforce::est
