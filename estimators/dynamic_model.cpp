// SPDX-License-Identifier: MIT
#include "estimators/dynamic_model.hpp"

#include <algorithm>
#include <cmath>

namespace gripforce::est {

namespace {
bool positiveFinite(double v) { return std::isfinite(v) && v > 0.0; }

/// sinh x. Cable stretches are sub-millimetre; below |x| = 1e-2 the odd Taylor series to x⁹ is exact in
/// double precision (next term x¹¹/11! < 3e-30) and several times cheaper than libm's sinh.
inline double sinhFast(double x) {
  if (std::abs(x) >= 1e-2) return std::sinh(x);
  const double x2 = x * x;
  return x * (1.0 + x2 / 6.0 * (1.0 + x2 / 20.0 * (1.0 + x2 / 42.0 * (1.0 + x2 / 72.0))));
}

/// tanh x through one exp: tanh|x| = (1 − e^{−2|x|}) / (1 + e^{−2|x|}); glibc's tanh goes through expm1 and
/// costs twice as much. Absolute error < 1e-16 (the 1 − e cancellation for tiny x is absolute, not relative,
/// which is what a friction torque needs). Saturates exactly at |x| > 20.
inline double tanhFast(double x) {
  const double ax = std::abs(x);
  if (ax > 20.0) return std::copysign(1.0, x);
  const double e = std::exp(-2.0 * ax);
  return std::copysign((1.0 - e) / (1.0 + e), x);
}
bool nonNegativeFinite(double v) { return std::isfinite(v) && v >= 0.0; }
}  // namespace

std::string validateJawModelParams(const JawModelParams& p) {
  if (!positiveFinite(p.motor_inertia_kg_m2)) return "motor_inertia_kg_m2 must be > 0";
  if (!nonNegativeFinite(p.motor_coulomb_nm)) return "motor_coulomb_nm must be >= 0";
  if (!nonNegativeFinite(p.motor_viscous_nm_s)) return "motor_viscous_nm_s must be >= 0";
  if (!positiveFinite(p.motor_radius_m)) return "motor_radius_m must be > 0";
  if (!positiveFinite(p.link_radius_m)) return "link_radius_m must be > 0";
  if (!positiveFinite(p.link_inertia_kg_m2)) return "link_inertia_kg_m2 must be > 0";
  if (!nonNegativeFinite(p.link_coulomb_nm)) return "link_coulomb_nm must be >= 0";
  if (!nonNegativeFinite(p.link_viscous_nm_s)) return "link_viscous_nm_s must be >= 0";
  if (!positiveFinite(p.cable_stiffness_n_m)) return "cable_stiffness_n_m must be > 0";
  if (!nonNegativeFinite(p.cable_damping_n_s_m)) return "cable_damping_n_s_m must be >= 0";
  if (!positiveFinite(p.coulomb_speed_rad_s)) return "coulomb_speed_rad_s must be > 0";
  if (!positiveFinite(p.contact_lever_m)) return "contact_lever_m must be > 0";
  if (p.force_direction != 1.0 && p.force_direction != -1.0) return "force_direction must be +1 or -1";
  return {};
}

JawDynamics::JawDynamics(const JawModelParams& params)
    : p_(params),
      inv_motor_inertia_(1.0 / params.motor_inertia_kg_m2),
      inv_link_inertia_(1.0 / params.link_inertia_kg_m2),
      inv_coulomb_speed_(1.0 / params.coulomb_speed_rad_s) {
  // Linearised at rest the jaw is M q̈ + C q̇ + K q = 0 with q = (q_m, q_l), M = diag(A_m, A_l),
  //   C = [2b_e r_m² + F_vm + F_cm/v_c, −2b_e r_m r_l; −2b_e r_m r_l, 2b_e r_l² + F_vl + F_cl/v_c],
  //   K = 2k_e [r_m², −r_m r_l; −r_m r_l, r_l²]   (∂γ/∂Δ = 2 k_e at Δ = 0, tanh slope 1/v_c at 0).
  // For an eigenpair (λ, v), vᴴMv = 1: λ² + c λ + k = 0 with c = vᴴCv, k = vᴴKv, so |λ| ≤ c for real λ and
  // |λ| = √k for complex λ. Hence ρ ≤ max(λ_max(M^-½ C M^-½), √λ_max(M^-½ K M^-½)): closed form, rigorous.
  const double rm = p_.motor_radius_m;
  const double rl = p_.link_radius_m;
  const double b2 = 2.0 * p_.cable_damping_n_s_m;
  const double k2 = 2.0 * p_.cable_stiffness_n_m;
  const double sm = std::sqrt(inv_motor_inertia_);
  const double sl = std::sqrt(inv_link_inertia_);
  const auto max_eig = [](double a, double b, double d) {
    return 0.5 * (a + d) + std::sqrt(0.25 * (a - d) * (a - d) + b * b);
  };
  const double c_max =
      max_eig((b2 * rm * rm + p_.motor_viscous_nm_s + p_.motor_coulomb_nm * inv_coulomb_speed_) * sm * sm,
              -b2 * rm * rl * sm * sl,
              (b2 * rl * rl + p_.link_viscous_nm_s + p_.link_coulomb_nm * inv_coulomb_speed_) * sl * sl);
  const double k_max = max_eig(k2 * rm * rm * sm * sm, -k2 * rm * rl * sm * sl, k2 * rl * rl * sl * sl);
  rho_ = std::max(c_max, std::sqrt(k_max));
}

JawForces JawDynamics::forces(const State& x) const noexcept {
  JawForces f;
  const double rm = p_.motor_radius_m;
  const double rl = p_.link_radius_m;
  f.stretch_m = x(kMotorPos) * rm - x(kLinkPos) * rl;
  const double stretch_rate = x(kMotorVel) * rm - x(kLinkVel) * rl;
  // k_e (e^{Δ} − e^{−Δ}) = 2 k_e sinh Δ: same function, no cancellation for the sub-millimetre stretches.
  f.tension_n =
      2.0 * p_.cable_stiffness_n_m * sinhFast(f.stretch_m) + 2.0 * p_.cable_damping_n_s_m * stretch_rate;
  f.motor_friction_nm = p_.motor_coulomb_nm * tanhFast(x(kMotorVel) * inv_coulomb_speed_) +
                        p_.motor_viscous_nm_s * x(kMotorVel);
  f.link_friction_nm =
      p_.link_coulomb_nm * tanhFast(x(kLinkVel) * inv_coulomb_speed_) + p_.link_viscous_nm_s * x(kLinkVel);
  f.external_torque_nm = p_.force_direction * p_.contact_lever_m * x(kForce);
  return f;
}

JawDynamics::State JawDynamics::derivative(const State& x, double torque_nm) const noexcept {
  const JawForces f = forces(x);
  State dx;
  dx(kMotorPos) = x(kMotorVel);
  dx(kMotorVel) = (torque_nm - p_.motor_radius_m * f.tension_n - f.motor_friction_nm) * inv_motor_inertia_;
  dx(kLinkPos) = x(kLinkVel);
  dx(kLinkVel) =
      (p_.link_radius_m * f.tension_n - f.link_friction_nm + f.external_torque_nm) * inv_link_inertia_;
  dx(kForce) = 0.0;
  return dx;
}

}  // namespace gripforce::est
