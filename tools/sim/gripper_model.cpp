// SPDX-License-Identifier: MIT
#include "tools/sim/gripper_model.hpp"

#include <algorithm>
#include <cmath>

namespace gripforce::cli::sim {

namespace {

/// e^x − e^{−x} = 2 sinh x. Cable stretches are below a millimetre, where the odd Taylor series to x⁷ is
/// exact in double precision (next term x⁹/181440 < 1e-23 for |x| < 1e-2) and several times cheaper.
inline double expDifference(double x) {
  if (std::abs(x) < 1e-2) {
    const double x2 = x * x;
    return 2.0 * x * (1.0 + x2 / 6.0 * (1.0 + x2 / 20.0 * (1.0 + x2 / 42.0)));
  }
  return 2.0 * std::sinh(x);
}

/// Smooth sign: ω/√(ω²+ω_s²). A discontinuous sign() would make the RK4 step size-dependent forever.
inline double smoothSign(double w, double ws) { return w / std::sqrt(w * w + ws * ws); }

}  // namespace

GripperParams GripperParams::nominal() {
  GripperParams p;
  JointParams& roll = p.joint[kRoll];
  roll.link_radius_m = 5e-3;
  roll.link_inertia_kg_m2 = 1e-5;  // shaft, wrist and jaws about the shaft axis
  roll.link_coulomb_nm = 3e-3;     // shaft seal and bearings
  roll.link_viscous_nm_s = 5e-4;
  JointParams& wrist = p.joint[kWrist];
  wrist.link_radius_m = 4e-3;
  wrist.link_inertia_kg_m2 = 5e-6;  // distal clevis with both jaws
  wrist.link_coulomb_nm = 2e-3;
  wrist.link_viscous_nm_s = 3e-4;
  // Jaw cables run over the wrist idlers: holding a jaw angle while the wrist turns needs c·ψ of capstan.
  p.joint[kJawLeft].wrist_coupling = 0.5;
  p.joint[kJawRight].wrist_coupling = 0.5;
  return p;
}

void GripperParams::scaleFriction(double scale) {
  for (JointParams& j : joint) {
    j.motor_coulomb_nm *= scale;
    j.motor_viscous_nm_s *= scale;
    j.link_coulomb_nm *= scale;
    j.link_viscous_nm_s *= scale;
    j.pulley_coulomb_n *= scale;
    j.pulley_tension_coeff *= scale;
    j.pulley_viscous_n_s_m *= scale;
  }
}

void GripperParams::applyLubrication(double factor) {
  // A fluid film replaces boundary (Coulomb) friction by viscous shear inside the instrument; the motor
  // pack is outside the patient and keeps its friction.
  for (JointParams& j : joint) {
    j.link_coulomb_nm /= factor;
    j.pulley_coulomb_n /= factor;
    j.pulley_tension_coeff /= factor;
    j.link_viscous_nm_s *= factor;
    j.pulley_viscous_n_s_m *= factor;
  }
}

GripperModel::GripperModel(const GripperParams& params) : p_(params) {}

double GripperModel::stretch(const State& x, std::size_t j) const {
  const JointParams& jp = p_.joint[j];
  // ICRA 2016 eq. 2 argument q_m r_m − q_l r_l, plus the wrist coupling of the jaw cables.
  return jp.motor_radius_m * (motorPos(x, j) - jp.wrist_coupling * linkPos(x, kWrist)) -
         jp.link_radius_m * linkPos(x, j);
}

double GripperModel::stretchRate(const State& x, std::size_t j) const {
  const JointParams& jp = p_.joint[j];
  return jp.motor_radius_m * (motorVel(x, j) - jp.wrist_coupling * linkVel(x, kWrist)) -
         jp.link_radius_m * linkVel(x, j);
}

double GripperModel::tension(double stretch_m, double rate_m_s) const {
  // γ = k_e (e^{Δ} − e^{−Δ}) + 2 b_e Δ̇ (ICRA 2016 eq. 2), Δ in metres as in the paper.
  return p_.cable_stiffness_n_m * expDifference(stretch_m) + 2.0 * p_.cable_damping_n_s_m * rate_m_s;
}

GripperModel::Contact GripperModel::contact(const State& x) const {
  Contact c;
  const TubeParams& t = p_.tube;
  if (!t.present) return c;
  const double th_l = linkPos(x, kJawLeft);
  const double th_r = linkPos(x, kJawRight);
  // Jaw angles open away from the instrument axis; the tube lies across the line of contacts, so the gap
  // it sees is d_L sin θ_L + d_R sin θ_R and ∂gap/∂θ_j = d_j cos θ_j is the moment arm.
  c.arm_m = {t.contact_left_m * std::cos(th_l), t.contact_right_m * std::cos(th_r)};
  const double gap = t.contact_left_m * std::sin(th_l) + t.contact_right_m * std::sin(th_r);
  const double delta = t.diameter_m - gap;
  if (delta <= 0.0) return c;
  const double delta_rate = -(c.arm_m[0] * linkVel(x, kJawLeft) + c.arm_m[1] * linkVel(x, kJawRight));
  const double elastic = t.stiffness_n_m_pow * std::pow(delta, t.exponent);
  // Hunt & Crossley 1975: the damping scales with the elastic force, so it vanishes at first touch; the
  // tube never pulls the jaws (force ≥ 0 on release).
  c.force_n = std::max(0.0, elastic * (1.0 + 1.5 * t.damping_s_m * delta_rate));
  c.compression_m = delta;
  return c;
}

void GripperModel::derivative(const State& x, const Torques& tau, State& dx) const {
  const double ws = p_.friction_speed_rad_s;
  const Contact c = contact(x);
  double wrist_reaction_nm = 0.0;
  std::array<double, kJoints> link_torque_nm{};
  for (std::size_t j = 0; j < kJoints; ++j) {
    const JointParams& jp = p_.joint[j];
    const double gamma = tension(stretch(x, j), stretchRate(x, j));
    const double wm = motorVel(x, j);
    const double wl = linkVel(x, j);
    const double motor_friction = jp.motor_coulomb_nm * smoothSign(wm, ws) + jp.motor_viscous_nm_s * wm;
    // Cable-pulley friction grows with the tension pressing the cable on its pulleys (Miyasaka et al. 2015).
    const double pulley_friction_n =
        (jp.pulley_coulomb_n + jp.pulley_tension_coeff * std::abs(gamma)) * smoothSign(wl, ws) +
        jp.pulley_viscous_n_s_m * jp.link_radius_m * wl;
    const double link_friction = jp.link_coulomb_nm * smoothSign(wl, ws) + jp.link_viscous_nm_s * wl;
    dx[kStatesPerJoint * j] = wm;
    dx[kStatesPerJoint * j + 1] =
        (tau[j] - jp.motor_radius_m * gamma - motor_friction) / jp.motor_inertia_kg_m2;
    dx[kStatesPerJoint * j + 2] = wl;
    link_torque_nm[j] = jp.link_radius_m * (gamma - pulley_friction_n) - link_friction;
    wrist_reaction_nm += jp.wrist_coupling * jp.motor_radius_m * gamma;  // −∂U/∂ψ of the coupled cables
  }
  link_torque_nm[kWrist] += wrist_reaction_nm;
  link_torque_nm[kJawLeft] += c.force_n * c.arm_m[0];
  link_torque_nm[kJawRight] += c.force_n * c.arm_m[1];
  for (std::size_t j = 0; j < kJoints; ++j) {
    dx[kStatesPerJoint * j + 3] = link_torque_nm[j] / p_.joint[j].link_inertia_kg_m2;
  }
}

void GripperModel::rk4Step(State& x, const Torques& tau, double dt_s) const {
  State k1, k2, k3, k4, tmp;
  derivative(x, tau, k1);
  for (std::size_t i = 0; i < kStates; ++i) tmp[i] = x[i] + 0.5 * dt_s * k1[i];
  derivative(tmp, tau, k2);
  for (std::size_t i = 0; i < kStates; ++i) tmp[i] = x[i] + 0.5 * dt_s * k2[i];
  derivative(tmp, tau, k3);
  for (std::size_t i = 0; i < kStates; ++i) tmp[i] = x[i] + dt_s * k3[i];
  derivative(tmp, tau, k4);
  for (std::size_t i = 0; i < kStates; ++i) x[i] += dt_s / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
}

Outputs GripperModel::outputs(const State& x) const {
  Outputs o;
  for (std::size_t j = 0; j < kJoints; ++j) o.cable_tension_n[j] = tension(stretch(x, j), stretchRate(x, j));
  const Contact c = contact(x);
  o.contact_force_n = c.force_n;
  o.compression_m = c.compression_m;
  o.sensor_force_n = {c.force_n * c.arm_m[0] / p_.tube.sensor_lever_m,
                      c.force_n * c.arm_m[1] / p_.tube.sensor_lever_m};
  return o;
}

double GripperModel::stiffestRate_1_s() const {
  const double ws = p_.friction_speed_rad_s;
  double rate = 0.0;
  for (const JointParams& jp : p_.joint) {
    const double cable_m = 2.0 * p_.cable_damping_n_s_m * jp.motor_radius_m * jp.motor_radius_m;
    const double cable_l = 2.0 * p_.cable_damping_n_s_m * jp.link_radius_m * jp.link_radius_m;
    const double motor = cable_m + jp.motor_coulomb_nm / ws + jp.motor_viscous_nm_s;
    const double link =
        cable_l + jp.link_coulomb_nm / ws + jp.link_viscous_nm_s +
        (jp.pulley_coulomb_n + jp.pulley_tension_coeff * kRateTensionN) * jp.link_radius_m / ws +
        jp.pulley_viscous_n_s_m * jp.link_radius_m * jp.link_radius_m;
    rate = std::max({rate, motor / jp.motor_inertia_kg_m2, link / jp.link_inertia_kg_m2});
  }
  return rate;
}

double GripperModel::motorForLink(std::size_t j, double link_rad, double wrist_rad) const {
  const JointParams& jp = p_.joint[j];
  return jp.link_radius_m / jp.motor_radius_m * link_rad + jp.wrist_coupling * wrist_rad;
}

State GripperModel::restState(const std::array<double, kJoints>& link_rad) const {
  State x{};
  for (std::size_t j = 0; j < kJoints; ++j) {
    x[kStatesPerJoint * j] = motorForLink(j, link_rad[j], link_rad[kWrist]);
    x[kStatesPerJoint * j + 2] = link_rad[j];
  }
  return x;
}

}  // namespace gripforce::cli::sim
