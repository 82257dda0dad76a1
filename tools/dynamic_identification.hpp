// SPDX-License-Identifier: MIT
#pragma once
// Identification of the dynamic-model UKF's jaw parameters from recordings with a force sensor
// (`gripforce identify`, docs/estimators.md "Identifying the dynamic model").
//
// Stage 1, linear least squares on the equation of motion the filter runs. The log holds the motor angles
// and torques and the measured grip force f, not the jaw angle. The filter's motor state is the
// coupling-compensated angle q_c = q_m − c ψ_m (c: wrist_motor_coupling, ψ_m the wrist motor angle,
// DynamicUkf::measuredMotor). With the cable stiff (its stretch is below 0.1 mm at the forces of interest)
// the jaw follows it, q_l = ρ q_c with ρ = r_m / r_l, and eliminating the tension γ between the motor and
// the link equations of estimators/dynamic_model.hpp gives
//   Γ − ρ² A_l q̈_c = A_m q̈_c + F_cm tanh(q̇_c/v_c) + ρ F_cl tanh(ρ q̇_c/v_c) + (F_vm + ρ² F_vl) q̇_c − ρ s L f.
// On one speed the motor and jaw friction are collinear, so one factor scales the given motor:jaw split of
// each (Coulomb, viscous). The equation is then linear in φ = (A_m, Coulomb factor, viscous factor, g) with
// g = −ρ s L the motor torque per newton of grip (which gives the contact lever L and its direction s, the
// radii being geometry); c enters non-linearly and is found by a 1-D search on the residual (grid over
// [−2, 2], then golden section). A_l is not fitted: the filter's A_l is an effective value with a numerical
// purpose (estimators/dynamic_model.hpp, link_inertia_kg_m2; its torque is below 0.04 N of force).
// q̇, q̈ come from a quadratic Savitzky–Golay fit (zero phase, offline); Γ and f are smoothed by the same fit
// so that every term of the equation sees the same filter. Bounds: A_m ≥ 0.2 of the given value (> 0; the
// filter's RK4 sub-steps grow as 1/A_m), friction ≥ 0 (active set). Standard errors σ² (AᵀA)⁻¹, inflated by
// the window length because the filtered residuals are correlated over one window; c's from the curvature
// of the residual sum of squares. The cable's k_e, b_e and v_c do not enter this equation (the stretch is
// not observed): they stay as given.
//
// Stage 2, the noise: the UKF runs on the training recordings for each force random-walk σ of a grid, and
// the smallest σ whose ±3σ coverage of the measured force reaches the target is kept (coverage grows with
// it, the mean error is flat or grows).
//
// Offline code: allocates, throws std::runtime_error with a message for the user.
#include <cstddef>
#include <span>
#include <string>
#include <vector>

#include "estimators/dynamic_ukf.hpp"
#include "tools/log_cycles.hpp"

namespace gripforce::cli {

/// One uniformly sampled stretch of one jaw's signals (no gap, no unusable cycle inside).
struct JawSeries {
  double period_s = 1e-3;         ///< sample period [s]
  std::vector<double> motor_rad;  ///< q_m [rad]
  std::vector<double> wrist_rad;  ///< ψ_m, the wrist motor angle [rad]
  std::vector<double> torque_nm;  ///< Γ [N·m]
  std::vector<double> force_n;    ///< measured grip force [N]
};

struct IdentifyOptions {
  std::size_t half_window = 10;      ///< Savitzky–Golay half window h (window 2h + 1 samples)
  double min_moving_fraction = 0.1;  ///< fewer rows with |q̇_m| > 2.3 v_c than this: refused [-]
  std::size_t min_rows = 200;        ///< fewer regression rows than this: refused
  double max_condition = 1e5;        ///< condition number of the column-scaled regressor above: refused [-]
  /// Lower bound on A_m as a fraction of the given value: the filter's stiffness radius, hence its RK4
  /// sub-steps per cycle, grows as 1/A_m (estimators/dynamic_ukf.hpp, kMaxSubsteps) [-].
  double min_inertia_fraction = 0.2;
  bool fit_torque_sign = true;  ///< choose the drive's torque sign by the residual; false: `torque_sign`
  double torque_sign = 1.0;     ///< the torque sign when not chosen (+1 or −1)
  bool fit_coupling = true;     ///< search c; false: keep `coupling` below
  double coupling = 0.0;        ///< c when not searched [rad/rad]
};

/// One fitted quantity with its standard error and bounds, for the printed table and the TOML header.
struct FittedQuantity {
  std::string name;  ///< e.g. "reflected inertia A_m + rho^2 A_l"
  std::string unit;  ///< e.g. "kg m^2"
  double value = 0.0;
  double se = 0.0;        ///< standard error (same unit)
  double lower = 0.0;     ///< bound used by the fit (-inf: none)
  double upper = 0.0;     ///< bound used by the fit (+inf: none)
  bool at_bound = false;  ///< the fit ended on the bound (its SE is then 0: fixed there)
};

struct LinearFitResult {
  est::JawModelParams params;              ///< nominal with the fitted quantities applied
  double coupling = 0.0;                   ///< c, wrist_motor_coupling [rad/rad]
  bool coupling_fitted = false;            ///< c was searched (the wrist moved), else as given
  double torque_sign = 1.0;                ///< the drive's torque sign (DynamicUkfConfig::torque_sign)
  std::vector<FittedQuantity> quantities;  ///< every fitted parameter
  std::size_t rows = 0;                    ///< regression rows used
  std::size_t moving_rows = 0;             ///< of them with |q̇_m| > 2.3 v_c
  double residual_rms_nm = 0.0;            ///< RMS of Γ − model [N·m]
  double torque_rms_nm = 0.0;              ///< RMS of the smoothed Γ [N·m] (for R²)
  double condition = 0.0;                  ///< condition number of the column-scaled regressor
};

/// Quadratic Savitzky–Golay value, first and second derivative at every sample of y whose window of
/// 2h + 1 samples lies inside y (indices h .. n−h−1; the others are left 0). period_s: sample spacing.
struct SavitzkyGolay {
  std::vector<double> value, first, second;
};
[[nodiscard]] SavitzkyGolay savitzkyGolay(std::span<const double> y, std::size_t h, double period_s);

/// Stage 1 over every series (pooled). Throws std::runtime_error on too few rows or moving rows, no force
/// in the data, or a singular regressor.
[[nodiscard]] LinearFitResult fitJawModel(std::span<const JawSeries> series,
                                          const est::JawModelParams& nominal,
                                          const IdentifyOptions& options = {});

/// Splits one recording into the series of jaw `jaw`: usable cycles with a force frame and the jaw's drive
/// enabled, cut where a cycle is missing or its interval is off the median period by more than 10 %.
[[nodiscard]] std::vector<JawSeries> jawSeries(const Recording& rec, const est::InstrumentMap& instrument,
                                               std::size_t jaw);

/// The dynamic UKF run over recordings, scored against the measured force of the listed jaws.
struct UkfScore {
  std::size_t cycles = 0;   ///< valid estimates scored
  double mean_abs_n = 0.0;  ///< mean |f̂ − f| [N]
  double coverage = 0.0;    ///< fraction with |f̂ − f| ≤ 3σ [-]
};
[[nodiscard]] UkfScore scoreDynamicUkf(const est::DynamicUkfConfig& config,
                                       const est::InstrumentMap& instrument,
                                       std::span<const Recording> recordings, std::span<const bool> jaws);

}  // namespace gripforce::cli
