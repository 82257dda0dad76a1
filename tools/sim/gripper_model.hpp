// SPDX-License-Identifier: MIT
#pragma once
// Continuous-time physics of the cable-driven 10 mm gripper (docs/simulator.md gives every equation and the
// source of every parameter). Pure math: no I/O, no allocation, no randomness. Joints are indexed as the
// protocol's motors: 0 roll, 1 wrist, 2 jaw left, 3 jaw right.
#include <array>
#include <cstddef>

namespace gripforce::cli::sim {

inline constexpr std::size_t kJoints = 4;          ///< roll, wrist, jaw left, jaw right
inline constexpr std::size_t kRoll = 0;            ///< joint index of the roll axis
inline constexpr std::size_t kWrist = 1;           ///< joint index of the wrist
inline constexpr std::size_t kJawLeft = 2;         ///< joint index of the left jaw
inline constexpr std::size_t kJawRight = 3;        ///< joint index of the right jaw
inline constexpr std::size_t kStatesPerJoint = 4;  ///< q_m, q̇_m, q_l, q̇_l
inline constexpr std::size_t kStates = kJoints * kStatesPerJoint;

/// One joint's drive train: motor/capstan, cable (ICRA 2016 eq. 2) and link. Units: SI, angles in rad.
struct JointParams {
  double motor_inertia_kg_m2 = 5e-5;   ///< A_m: motor + gearbox + capstan, at the capstan [kg·m²]
  double motor_coulomb_nm = 0.01;      ///< F_cm: motor-side Coulomb friction [N·m]
  double motor_viscous_nm_s = 2e-3;    ///< F_vm: motor-side viscous friction [N·m·s/rad]
  double motor_radius_m = 5e-3;        ///< r_m: motor capstan radius [m]
  double link_radius_m = 3e-3;         ///< r_l: link (jaw / wrist / roll) pulley radius [m]
  double link_inertia_kg_m2 = 2e-6;    ///< effective link inertia incl. pulley and distal cable [kg·m²]
  double link_coulomb_nm = 1.5e-3;     ///< link pivot Coulomb friction [N·m]
  double link_viscous_nm_s = 2e-4;     ///< link pivot viscous friction [N·m·s/rad]
  double pulley_coulomb_n = 0.3;       ///< cable-pulley Coulomb friction at zero tension [N]
  double pulley_tension_coeff = 0.04;  ///< growth of cable-pulley friction with |cable tension| [N/N]
  double pulley_viscous_n_s_m = 5.0;   ///< cable-pulley viscous friction [N·s/m of cable speed]
  double wrist_coupling = 0.0;         ///< c: capstan rad needed per wrist rad at a fixed link angle [-]
};

/// Latex tube between the jaws: Hunt–Crossley contact F = k δ^n (1 + 3/2 α δ̇), δ ≥ 0.
struct TubeParams {
  bool present = true;               ///< false: free motion, the jaws touch nothing
  double diameter_m = 10e-3;         ///< D: uncompressed outer diameter [m] (seed: 10 mm latex tube)
  double stiffness_n_m_pow = 1.8e4;  ///< k [N/m^n]
  double exponent = 1.5;             ///< n [-] (Hertzian-like stiffening)
  double damping_s_m = 0.4;          ///< α, Hunt–Crossley damping factor [s/m]
  double contact_left_m = 9.0e-3;    ///< d_L: pivot-to-contact distance on the left jaw [m]
  double contact_right_m = 10.5e-3;  ///< d_R: pivot-to-contact distance on the right jaw [m]
  double sensor_lever_m = 10e-3;     ///< d_s: jaw force sensor distance from the pivot [m]
};

struct GripperParams {
  double cable_stiffness_n_m = 2.2e4;  ///< k_e, exponential cable model (ICRA 2016 eq. 2) [N/m]
  double cable_damping_n_s_m = 950.0;  ///< b_e (ICRA 2016 eq. 2) [N·s/m]
  double friction_speed_rad_s = 0.05;  ///< ω_s: Coulomb regularisation speed, sign(ω) ≈ ω/√(ω²+ω_s²) [rad/s]
  std::array<JointParams, kJoints> joint{};
  TubeParams tube{};

  /// The documented default gripper (docs/simulator.md, table "Parameters").
  static GripperParams nominal();
  /// Multiply every friction term (motor, link, cable-pulley; Coulomb and viscous) by `scale`.
  void scaleFriction(double scale);
  /// Lubrication change: instrument Coulomb terms (link, cable-pulley) ÷ factor, instrument viscous × factor.
  void applyLubrication(double factor);
};

/// Full state, joint-major: x[4 j + 0] = q_m [rad], +1 q̇_m [rad/s], +2 q_l [rad], +3 q̇_l [rad/s].
using State = std::array<double, kStates>;
/// Motor torques Γ applied over a step [N·m].
using Torques = std::array<double, kJoints>;

[[nodiscard]] inline double motorPos(const State& x, std::size_t j) { return x[kStatesPerJoint * j]; }
[[nodiscard]] inline double motorVel(const State& x, std::size_t j) { return x[kStatesPerJoint * j + 1]; }
[[nodiscard]] inline double linkPos(const State& x, std::size_t j) { return x[kStatesPerJoint * j + 2]; }
[[nodiscard]] inline double linkVel(const State& x, std::size_t j) { return x[kStatesPerJoint * j + 3]; }

/// Algebraic outputs of a state (not integrated).
struct Outputs {
  std::array<double, kJoints> cable_tension_n{};  ///< γ per joint [N]
  double contact_force_n = 0.0;                   ///< tube contact force along the line of contacts [N]
  std::array<double, 2> sensor_force_n{};         ///< jaw contact torque / d_s, left, right [N]
  double compression_m = 0.0;                     ///< tube compression δ [m] (0 without contact)
};

class GripperModel {
 public:
  explicit GripperModel(const GripperParams& params);

  [[nodiscard]] const GripperParams& params() const { return p_; }

  /// ẋ = f(x, Γ).
  void derivative(const State& x, const Torques& tau, State& dx) const;
  /// One classical RK4 step of length dt_s with Γ held constant.
  void rk4Step(State& x, const Torques& tau, double dt_s) const;
  /// Tensions and contact forces at state x.
  [[nodiscard]] Outputs outputs(const State& x) const;
  /// A state at rest with the given link angles and every cable unstretched.
  [[nodiscard]] State restState(const std::array<double, kJoints>& link_rad) const;
  /// Upper bound of the fastest decay rate |λ| of the linearised dynamics [1/s]: per body, the sum of every
  /// damping-like slope (cable 2 b_e r², Coulomb F/ω_s, viscous) over its inertia, for tensions up to
  /// kRateTensionN. RK4 is stable for |λ| h < 2.78; the simulator keeps |λ| h ≤ 2.
  [[nodiscard]] double stiffestRate_1_s() const;
  static constexpr double kRateTensionN = 20.0;  ///< cable tension assumed by stiffestRate_1_s [N]
  /// Capstan angle that leaves joint j's cable unstretched at link angle q_l and wrist angle ψ.
  [[nodiscard]] double motorForLink(std::size_t j, double link_rad, double wrist_rad) const;

 private:
  struct Contact {
    double force_n = 0.0;           ///< along the line of contacts [N]
    double compression_m = 0.0;     ///< δ [m]
    std::array<double, 2> arm_m{};  ///< ∂gap/∂θ_j: moment arm of the contact force about each jaw pivot [m]
  };
  [[nodiscard]] Contact contact(const State& x) const;
  [[nodiscard]] double stretch(const State& x, std::size_t j) const;
  [[nodiscard]] double stretchRate(const State& x, std::size_t j) const;
  [[nodiscard]] double tension(double stretch_m, double rate_m_s) const;

  GripperParams p_;
};

}  // namespace gripforce::cli::sim
