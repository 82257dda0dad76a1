// SPDX-License-Identifier: MIT
#pragma once
// The dynamic-model UKF of Li et al. (ICRA 2016): per jaw, a square-root UKF (estimators/ukf.hpp) over the
// jaw model of estimators/dynamic_model.hpp, RK4 inside the time update (estimators/rk4.hpp), the motor
// encoder as the only observation, and the paper's bounding filter (eq. 5) on the force estimate.
//
// Only the two jaws are estimated. The paper's state (eq. 3) also carries roll and wrist, whose external
// forces "are always zero"; they would cost 2× the sigma points and feed nothing into the jaw estimates
// (the paper's model has no coupling between axes), so they are left out. The wrist motor position may enter
// a jaw's measurement through wrist_motor_coupling, which the paper's model lacks (its §V lists cable
// coupling as a limitation); the default 0 is the paper's model.
//
// One step per jaw (docs/estimators.md):
//   setProcessNoise(dt); predict(RK4 of the jaw model over dt); fuseMotorPosition(z); boundForce();
#include <array>
#include <cmath>
#include <cstdint>
#include <string>

#include "estimators/dynamic_model.hpp"
#include "estimators/estimator.hpp"
#include "estimators/ukf.hpp"

namespace gripforce::est {

/// Filter noise model of one jaw. Process noise is continuous-time white noise on each state's rate:
/// Q = diag(σᵢ²)·dt, so the tuning does not depend on the cycle rate.
struct JawNoiseConfig {
  double motor_pos_rw_rad_per_sqrt_s = 1e-3;   ///< σ on q̇_m model error [rad/√s]
  double motor_vel_rw_rad_s_per_sqrt_s = 5.0;  ///< σ on q̈_m model error [rad/s/√s]
  double link_pos_rw_rad_per_sqrt_s = 1e-3;    ///< σ on q̇_l model error [rad/√s]
  double link_vel_rw_rad_s_per_sqrt_s = 5.0;   ///< σ on q̈_l model error [rad/s/√s]
  double force_rw_n_per_sqrt_s = 3.0;          ///< σ of the random-walk grip force [N/√s]
  double motor_pos_meas_rad = 1e-4;            ///< encoder noise incl. quantisation, 1 σ [rad]
  double prior_motor_vel_rad_s = 0.5;          ///< initial 1 σ of q̇_m [rad/s]
  double prior_link_pos_rad = 0.05;            ///< initial 1 σ of q_l around the unstretched angle [rad]
  double prior_link_vel_rad_s = 0.5;           ///< initial 1 σ of q̇_l [rad/s]
  double prior_force_n = 2.0;                  ///< initial 1 σ of f_ex [N]
};

/// Bounding filter (paper eq. 5, ref. [20] Nahi & Weiss 1978). Per step, with ẋ the UKF's force change and
/// Δu the change of the static force equivalent of the (low-passed) motor torque:
///   ẋ' = ẋ                 if (ηΔu − ẋ)/(ηΔu) ≤ ω    (the force follows at least (1 − ω) of ηΔu)
///   ẋ' = ηΔu (1 − ω)       otherwise
/// η and ω compare two increments over the same interval, so they are dimensionless and rate-independent
/// for smooth signals: the paper's 10 Hz values hold at 1 kHz. What does not carry over is noise: a 1 ms
/// torque increment is dominated by current-sensing noise, so Δu is taken from the torque low-passed with
/// the paper's 0.1 s period (torque_lowpass_s); docs/estimators.md has the derivation.
struct BoundingFilterConfig {
  bool enabled = true;
  double eta = 0.3;               ///< η (paper: 0.3 at 10 Hz) [-]
  double omega = 0.75;            ///< ω (paper: 0.75 at 10 Hz) [-]
  double torque_lowpass_s = 0.1;  ///< time constant of the torque low-pass feeding Δu [s]
  double min_step_n = 1e-9;       ///< |ηΔu| below this: no bound this step (avoids 0/0) [N]
};

/// Paper eq. 5 for one step: the bounded force change ẋ'_t given the estimate's change ẋ_t [N] and the
/// bound's change ηΔu_t [N]; |ηΔu_t| < min_step_n passes ẋ_t through.
[[nodiscard]] inline double boundingFilterStep(double step_n, double eta_du_n, double omega,
                                               double min_step_n) noexcept {
  if (!(std::abs(eta_du_n) >= min_step_n)) return step_n;
  if ((eta_du_n - step_n) / eta_du_n <= omega) return step_n;
  return eta_du_n * (1.0 - omega);
}

struct DynamicUkfConfig {
  std::array<JawModelParams, kJaws> jaw{};                   ///< left, right
  std::array<JawNoiseConfig, kJaws> noise{};                 ///< left, right
  std::array<double, kJaws> wrist_motor_coupling{0.0, 0.0};  ///< jaw capstan rad per wrist-motor rad [-]
  /// +1: a positive reported motor torque turns the motor towards +q_m (the model's convention, the
  /// simulator's); −1: the drive reports torque the other way round (the MRDLab bench, docs/real-data.md).
  /// The filter uses torque_sign × the reported torque throughout. `gripforce identify` finds it.
  std::array<double, kJaws> torque_sign{1.0, 1.0};
  BoundingFilterConfig bounding{};
  UnscentedParams unscented{};      ///< α, β, κ (defaults 1, 2, 0: see ukf.hpp)
  double max_dt_s = 0.05;           ///< longer gaps re-initialise instead of predicting [s]
  double max_abs_torque_nm = 10.0;  ///< larger |Γ| is a corrupt input: held, flagged degraded [N·m]
};

/// Empty when usable, else a message naming the offending key (e.g. "jaw[1].motor_radius_m must be > 0").
[[nodiscard]] std::string validateDynamicUkfConfig(const DynamicUkfConfig& config);

/// Diagnostics of one jaw filter.
struct JawFilterStats {
  std::uint64_t steps = 0;          ///< measurement updates done
  std::uint64_t failures = 0;       ///< UKF steps that failed and re-initialised
  std::uint64_t bounded_steps = 0;  ///< steps where the bounding filter changed the force
  UkfStatus last_status = UkfStatus::kOk;
  int last_substeps = 0;  ///< RK4 sub-steps of the last time update
};

class DynamicUkf final : public Estimator {
 public:
  static constexpr int kMaxSubsteps = 64;  ///< cap on RK4 sub-steps per cycle (bounded step cost)
  using JawUkf = SquareRootUkf<JawDynamics::kStateDim, 1>;

  /// Throws std::invalid_argument with validateDynamicUkfConfig()'s message on a bad config, or if the map's
  /// motors are out of range (construction time only). `instrument` says which motors drive the jaws and
  /// the wrist: the `[protocol]` map.
  explicit DynamicUkf(const DynamicUkfConfig& config = {}, const InstrumentMap& instrument = {});

  [[nodiscard]] EstimatorKind kind() const override { return EstimatorKind::kDynamicUkf; }
  void reset() override;
  void step(const CycleInput& in, CycleOutput& out) noexcept override;
  [[nodiscard]] JawFlags skip(double dt_s) noexcept override;

  [[nodiscard]] const DynamicUkfConfig& config() const { return config_; }
  [[nodiscard]] const InstrumentMap& instrument() const { return instrument_; }
  [[nodiscard]] const JawUkf& filter(std::size_t jaw) const { return jaws_[jaw].ukf; }
  [[nodiscard]] const JawDynamics& model(std::size_t jaw) const { return jaws_[jaw].model; }
  [[nodiscard]] const JawFilterStats& stats(std::size_t jaw) const { return jaws_[jaw].stats; }

 private:
  struct Jaw {
    JawDynamics model;
    JawUkf ukf;
    JawFilterStats stats;
    bool initialised = false;
    double torque_lp_nm = 0.0;    ///< low-passed torque for the bounding filter [N·m]
    double force_n = 0.0;         ///< last output force [N]
    double last_torque_nm = 0.0;  ///< torque of the last complete cycle, held through skip() [N·m]
  };

  void initialise(std::size_t j, double z_rad, double torque_nm) noexcept;
  [[nodiscard]] UkfStatus predict(std::size_t j, double torque_nm, double dt_s) noexcept;
  [[nodiscard]] UkfStatus fuseMotorPosition(std::size_t j, double z_rad) noexcept;
  [[nodiscard]] bool boundForce(std::size_t j, double force_before_n, double torque_nm, double dt_s) noexcept;
  [[nodiscard]] double measuredMotor(std::size_t j, const CycleInput& in) const noexcept;
  void output(std::size_t j, JawEstimate& out, std::uint8_t flags) const noexcept;

  DynamicUkfConfig config_;
  InstrumentMap instrument_;
  std::array<Jaw, kJaws> jaws_;
};

}  // namespace gripforce::est
