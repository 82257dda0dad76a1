// SPDX-License-Identifier: MIT
#pragma once
// The simulated recording: the gripper physics (gripper_model.hpp) under a 1 kHz position controller that
// tracks repeated grasps, sampled by quantised encoders, noisy current sensing and a noisy jaw force sensor.
// Deterministic for a seed: every random draw comes from the project's own xoshiro256** streams, never from
// <random> distributions (their output differs between standard libraries).
//
//   gripforce::cli::sim::SimConfig cfg;            // defaults: grip scenario, 10 s, seed 1
//   cfg.duration_s = 2.0;
//   gripforce::cli::sim::Simulator sim(cfg);       // throws std::invalid_argument on a bad config
//   gripforce::cli::sim::SimSample s;
//   while (sim.next(s)) { use(s.measured_position_rad, s.measured_torque_nm, s.true_force_n); }
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "tools/sim/gripper_model.hpp"

namespace gripforce::cli::sim {

enum class Scenario : std::uint8_t {
  kGrip,  ///< repeated grasps of the latex tube
  kFree,  ///< the same kind of motion with no tube: the true grip force is exactly zero
};

inline constexpr double kCycleHz = 1000.0;         ///< control and sampling rate [Hz]
inline constexpr double kCycleS = 1.0 / kCycleHz;  ///< control period [s]

/// Seed motion ranges (RA-L 2017 §IV-B) and the assumed roll range.
struct MotionLimits {
  double jaw_min_rad = -0.87;       ///< seed: jaws between −0.87 …
  double jaw_max_rad = 1.39;        ///< … and 1.39 rad
  double jaw_speed_rad_s = 0.57;    ///< seed: jaw angular speed up to 0.57 rad/s
  double wrist_limit_rad = 0.87;    ///< seed: wrist between −0.87 and 0.87 rad
  double wrist_speed_rad_s = 0.75;  ///< seed: wrist speed up to 0.75 rad/s
  double roll_limit_rad = 0.8;      ///< assumed (the seed gives no roll range)
  double roll_speed_rad_s = 0.5;    ///< assumed
  double margin = 0.9;              ///< references stay within this fraction of each range (under grasp
                                    ///< loads the links deviate by their cable stretch, up to ~0.07 rad)
  double speed_margin = 0.85;       ///< reference peak speeds stay within this fraction (tracking overshoot)
};

/// Sensor models of the recording.
struct MeasurementParams {
  double encoder_counts_per_rev = 65536.0;  ///< motor encoder resolution at the capstan [counts/rev]
  double torque_noise_sd_nm = 1.5e-3;       ///< current-sensing noise on the reported torque, 1 σ [N·m]
  double torque_offset_nm = 0.0;            ///< current-sensing offset added to every reported torque, the
                                            ///< session offset of docs/estimators.md [N·m]
  double force_noise_sd_n = 0.05;           ///< jaw force sensor noise, 1 σ [N] (ICRA 2016 Table I)
  double force_spike_probability = 1e-3;    ///< chance per sample and jaw of a spike [-]
  double force_spike_min_n = 0.15;          ///< spike magnitude range [N] (Table I: max error 0.51–0.60 N)
  double force_spike_max_n = 0.55;
};

/// 1 kHz PID on each capstan position (discrete, on the quantised encoder), torque-saturated.
struct ControllerParams {
  double bandwidth_hz = 25.0;         ///< closed-loop bandwidth used to place the gains [Hz]
  double damping_ratio = 0.8;         ///< [-]
  double integral_ratio = 0.2;        ///< integral corner as a fraction of the bandwidth [-]
  double velocity_filter_hz = 150.0;  ///< first-order low-pass on the differentiated encoder [Hz]
  double torque_limit_nm = 0.2;       ///< drive torque saturation [N·m] (protocol field: ±0.327 N·m)
  double friction_feedforward = 1.0;  ///< fraction of the nominal Coulomb friction fed forward [-]
};

struct SimConfig {
  Scenario scenario = Scenario::kGrip;
  double duration_s = 10.0;           ///< recording length [s]; cycles = round(duration_s · 1000)
  std::uint64_t seed = 1;             ///< every random choice derives from it
  int substeps = 25;                  ///< RK4 steps per 1 ms cycle (25 → 40 µs); raised automatically
                                      ///< when overrides make the dynamics stiffer (effectiveSubsteps())
  double friction_scale = 1.0;        ///< multiplies every friction term [-]
  double tube_stiffness_scale = 1.0;  ///< multiplies the tube's k (the planner still assumes nominal) [-]
  double lubrication = 1.0;           ///< >1: instrument Coulomb ÷ x, viscous × x (GripperParams) [-]
  bool wrist_motion = true;           ///< false: the wrist reference stays at 0 rad
  double free_start_s = 0.0;          ///< grip: the jaws first move open, clear of the tube, this long
                                      ///< (an engagement routine: the free-motion calibration window) [s]
  GripperParams gripper = GripperParams::nominal();  ///< before the scale factors above are applied
  MotionLimits limits{};
  MeasurementParams measurement{};
  ControllerParams controller{};
};

/// Empty if the configuration is usable, else a message naming the bad field and its allowed range.
[[nodiscard]] std::string validateSimConfig(const SimConfig& config);

/// One 1 kHz cycle: what the drives and the force sensor report, and the truth behind it.
struct SimSample {
  std::uint64_t cycle = 0;                              ///< 0, 1, 2, …
  double time_s = 0.0;                                  ///< cycle · 1 ms [s]
  std::uint8_t sequence = 0;                            ///< cycle mod 256
  std::array<double, kJoints> measured_position_rad{};  ///< quantised capstan encoders [rad]
  std::array<double, kJoints> measured_torque_nm{};     ///< applied torque + current-sensing noise [N·m]
  std::array<double, 2> measured_force_n{};             ///< jaw force sensor, left, right, with noise [N]
  std::array<double, kJoints> motor_position_rad{};     ///< true capstan angle [rad]
  std::array<double, kJoints> applied_torque_nm{};      ///< Γ held over the cycle ending now [N·m]
  std::array<double, kJoints> link_position_rad{};      ///< true roll, wrist, jaw L, jaw R angles [rad]
  std::array<double, kJoints> link_velocity_rad_s{};    ///< their rates [rad/s]
  std::array<double, kJoints> reference_rad{};          ///< controller's link-angle reference [rad]
  std::array<double, 2> true_force_n{};                 ///< noise-free sensor-referred grip force L, R [N]
  double contact_force_n = 0.0;                         ///< tube contact force along the line of contacts [N]
};

class Simulator {
 public:
  explicit Simulator(const SimConfig& config);
  ~Simulator();
  Simulator(const Simulator&) = delete;
  Simulator& operator=(const Simulator&) = delete;

  [[nodiscard]] std::uint64_t totalCycles() const { return total_cycles_; }
  /// The effective physics parameters (scales applied).
  [[nodiscard]] const GripperParams& gripper() const;
  /// RK4 steps per cycle actually used: max(config.substeps, ⌈λ_max · 1 ms / 2⌉).
  [[nodiscard]] int effectiveSubsteps() const;
  /// Produces the next cycle; false once totalCycles() have been produced.
  bool next(SimSample& out);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::uint64_t total_cycles_ = 0;
};

/// Whole recording in memory (tests and in-process users; 1 s ≈ 0.4 MB).
[[nodiscard]] std::vector<SimSample> simulate(const SimConfig& config);

}  // namespace gripforce::cli::sim
