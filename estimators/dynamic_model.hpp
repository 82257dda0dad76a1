// SPDX-License-Identifier: MIT
#pragma once
// Process model of one jaw of a cable-driven instrument, after Li et al., "Dynamic modeling of cable driven
// elongated surgical instruments for sensorless grip force estimation", ICRA 2016 (the "dynamic-model paper",
// equations (1)-(3)); docs/estimators.md derives every line.
//
// State x = [q_m, q̇_m, q_l, q̇_l, f_ex]ᵀ (paper eq. 3 for one jaw), input Γ (motor torque):
// clang-format off
//   Δ      = q_m r_m − q_l r_l                                  cable stretch [m]             (eq. 2)
//   γ      = k_e (e^{Δ} − e^{−Δ}) + 2 b_e (q̇_m r_m − q̇_l r_l)   cable tension [N]             (eq. 2)
//   F_m    = F_cm tanh(q̇_m / v_c) + F_vm q̇_m                    motor friction [N·m]          (eq. 2, smooth sign)
//   A_m q̈_m = Γ − r_m γ − F_m                                   motor side                    (eq. 2, see sign note)
//   F_l    = F_cl tanh(q̇_l / v_c) + F_vl q̇_l                    link friction [N·m]           (eq. 1, diag terms)
//   A_l q̈_l = r_l γ − F_l + s L f_ex                             link side, Jᵀ F_ex = s L f    (eq. 1)
//   ḟ_ex   = 0 (+ white noise in the filter)                    random-walk force state
// clang-format on
// Sign note: eq. 2 prints F_l = −r_m γ inside q̈_m = (Γ − F_l − F_m)/A_m, which makes a leading motor pull
// itself further ahead (positive feedback, unstable). The physical reading, used here and by the simulator,
// is that the cable's reaction on the motor is −r_m γ. The convention (as in tools/sim): positive Γ and a
// positive stretch open the jaw (raise q_l), and a grasped object pushes the jaw open, so s = +1 and f_ex ≥ 0
// while gripping. C_m (Coriolis) and G vanish for a single revolute jaw about its own axis and are omitted.
//
// Smooth Coulomb friction: the UKF propagates sigma points that straddle q̇ = 0, where sign() is
// discontinuous; a discontinuity gives RK4 an error that does not shrink with the step and spreads the sigma
// points arbitrarily. tanh(q̇/v_c) agrees with sign(q̇) to within 2 % for |q̇| > 2.3 v_c.
//
// Pure math on fixed-size Eigen types: no allocation, no I/O.
#include <Eigen/Core>
#include <string>

namespace gripforce::est {

/// Every physical parameter of one jaw drive train. The dynamic-model paper publishes only k_e and b_e
/// (section II-B); the other defaults are the nominal 10 mm Raven-II-class jaw of tools/sim
/// (docs/simulator.md), with the simulator's tension-free cable-pulley friction folded into the link terms
/// and an effective link inertia (see link_inertia_kg_m2).
struct JawModelParams {
  double motor_inertia_kg_m2 = 5e-5;  ///< A_m: motor + capstan inertia at the capstan [kg·m²]
  double motor_coulomb_nm = 0.01;     ///< F_cm: motor Coulomb friction [N·m]
  double motor_viscous_nm_s = 2e-3;   ///< F_vm: motor viscous friction [N·m·s/rad]
  double motor_radius_m = 5e-3;       ///< r_m: motor capstan radius [m]
  double link_radius_m = 3e-3;        ///< r_l: jaw pulley radius [m]
  /// A_l: effective jaw inertia [kg·m²]. The bare jaw (≈ 2e-6) makes the cable-relaxation mode
  /// −(2 b_e r_l² + F_cl/v_c)/A_l ≈ −3·10⁴ s⁻¹, costing ~15 RK4 sub-steps per 1 ms; 2e-5 needs 3. The
  /// inertial torque it adds, A_l q̈_l, stays below 2e-5 · 20 rad/s² = 0.4 mN·m = 0.04 N at the 10 mm lever.
  double link_inertia_kg_m2 = 2e-5;
  double link_coulomb_nm = 2.4e-3;     ///< F_cl: jaw pivot + cable-pulley Coulomb friction [N·m]
  double link_viscous_nm_s = 2.45e-4;  ///< F_vl: jaw pivot + cable-pulley viscous friction [N·m·s/rad]
  double cable_stiffness_n_m = 2.2e4;  ///< k_e, exponential cable spring (paper §II-B) [N/m]
  double cable_damping_n_s_m = 950.0;  ///< b_e, cable damping (paper §II-B) [N·s/m]
  double coulomb_speed_rad_s = 0.05;   ///< v_c: speed scale of the tanh Coulomb smoothing [rad/s]
  double contact_lever_m = 0.01;       ///< L: jaw pivot to the point where f_ex is referred [m]
  double force_direction = 1.0;        ///< s: +1 when the grip force pushes the jaw towards +q_l, else −1
};

/// Empty when the parameters are usable, else a message naming the offending key.
[[nodiscard]] std::string validateJawModelParams(const JawModelParams& p);

/// Forces and torques of the jaw model at one state (for tests, diagnostics and documentation).
struct JawForces {
  double stretch_m = 0.0;           ///< Δ [m]
  double tension_n = 0.0;           ///< γ [N]
  double motor_friction_nm = 0.0;   ///< F_m [N·m]
  double link_friction_nm = 0.0;    ///< F_l [N·m]
  double external_torque_nm = 0.0;  ///< s L f_ex [N·m]
};

class JawDynamics {
 public:
  static constexpr int kStateDim = 5;
  using State = Eigen::Matrix<double, kStateDim, 1>;
  /// Named state indices.
  enum Index : int { kMotorPos = 0, kMotorVel = 1, kLinkPos = 2, kLinkVel = 3, kForce = 4 };

  explicit JawDynamics(const JawModelParams& params = {});

  [[nodiscard]] const JawModelParams& params() const { return p_; }

  /// ẋ = f(x, Γ); ḟ_ex = 0. Real-time safe.
  [[nodiscard]] State derivative(const State& x, double torque_nm) const noexcept;
  [[nodiscard]] JawForces forces(const State& x) const noexcept;

  /// Grip force that motor torque Γ holds in static equilibrium without friction [N]: the torque's
  /// force equivalent used by the bounding filter (f = −r_l Γ / (s r_m L)).
  [[nodiscard]] double staticForceOfTorque(double torque_nm) const noexcept {
    return -p_.link_radius_m * torque_nm / (p_.force_direction * p_.motor_radius_m * p_.contact_lever_m);
  }
  /// Link angle at which the cable is unstretched for motor angle q_m [rad].
  [[nodiscard]] double unstretchedLink(double motor_rad) const noexcept {
    return motor_rad * p_.motor_radius_m / p_.link_radius_m;
  }

  /// Upper bound ρ [1/s] on the spectral radius of the mechanical Jacobian linearised at rest (zero
  /// stretch and speed, where the smoothed Coulomb slope F_c/v_c is steepest). RK4 is stable for
  /// |h λ| ≲ 2.8; the filter uses h ≤ 2/ρ. Computed at construction.
  [[nodiscard]] double stiffnessRadius() const { return rho_; }

 private:
  JawModelParams p_;
  double inv_motor_inertia_ = 0.0;
  double inv_link_inertia_ = 0.0;
  double inv_coulomb_speed_ = 0.0;
  double rho_ = 0.0;
};

}  // namespace gripforce::est
