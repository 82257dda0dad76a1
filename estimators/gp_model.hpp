// SPDX-License-Identifier: MIT
#pragma once
// The data of a trained GP2/GP3 model: what training produces, what the frozen-model file stores
// (docs/model-format.md) and what the run-time predictor loads. Plain data, no behaviour.
//
// The GP (Rasmussen & Williams, "Gaussian Processes for Machine Learning" (GPML), §2.2 and Alg. 2.1) works on
// standardised data: x_s = (x − μ_x) / s_x per input, y_s = (y − μ_y) / s_y. In that space
//   k(x, x') = σ_f² exp(−½ Σ_d (x_d − x'_d)² / ℓ_d²) + σ_n² δ(x, x')            (RA-L 2017 Eq. 6)
// and the hyperparameters ℓ_d, σ_f, σ_n are dimensionless.
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "estimators/estimator.hpp"
#include "estimators/velocity_filter.hpp"

namespace gripforce::est {

/// Compile-time maximum number of training points per jaw: the run-time arrays never exceed it.
inline constexpr std::size_t kGpMaxPoints = 1024;
/// Compile-time maximum input dimension: q_m, Γ, q̇_m, q_wrist, or q_m, Γ, one of q̇_m / q_wrist, rest input.
/// GP3 with both the wrist and the rest input (5) is refused by training and the loader
/// (GpFeatureConfig::fitsMaxDims); raising it would grow every run-time array and the grid variance mode.
inline constexpr std::size_t kGpMaxDims = 4;
/// Probe inputs stored per jaw and recomputed at load.
inline constexpr std::size_t kGpMaxProbes = 16;
static_assert(kGpMaxPoints >= 1024, "docs promise at least 1024 training points per jaw");
/// Largest |cable coupling| a model may store (training refuses more, the loader rejects more) [rad/rad].
inline constexpr double kGpMaxCouplingRadRad = 10.0;
/// Largest motor-travel parameter of the rest input, S or L (training and loader alike) [rad].
inline constexpr double kGpMaxRestTravelRad = 100.0;
/// Largest OOD range margin, as a fraction of the training range (training and loader alike).
inline constexpr double kGpMaxRangeMargin = 10.0;

using GpVector = std::array<double, kGpMaxDims>;  ///< one input vector; entries past dims() are unused

/// The optional rest input: what a GP needs to know about a jaw motor that has stopped inside its friction
/// band (estimators/gp_features.hpp; docs/gp.md, "The jaw at rest"). The values are the model file's (byte
/// 21).
enum class RestInput : std::uint8_t {
  kNone = 0,
  kTravelTorque = 1,  ///< Γ averaged over the last L rad of motor travel, held while the motor is still [N·m]
  kPlay = 2,          ///< play operator: signed motor travel since the last reversal, saturated at ±S [rad]
};
/// Default travel parameter (L or S) of each kind [rad] (docs/gp.md, "The jaw at rest": chosen on MRDLab
/// L_2).
inline constexpr double kGpDefaultRestTravelTorqueRad = 0.05;
inline constexpr double kGpDefaultRestPlayRad = 0.05;

/// What one entry of a GP input vector is.
enum class GpInput : std::uint8_t {
  kPosition,    ///< q_m, or q_m − c·q_wrist with coupling compensation [rad]
  kTorque,      ///< Γ, the jaw motor torque [N·m]
  kVelocity,    ///< q̇_m from the VelocityFilter (GP3) [rad/s]
  kWrist,       ///< q_wrist, the wrist motor position [rad]
  kRestTorque,  ///< RestInput::kTravelTorque [N·m]
  kRestPlay,    ///< RestInput::kPlay [rad]
};
/// Most inputs a feature config can ask for (GP3 + wrist + rest; more than kGpMaxDims, which refuses it).
inline constexpr std::size_t kGpMaxLayoutInputs = 5;
/// The inputs of a feature config in vector order: GpFeatureConfig::layout(), the one definition of the
/// order that the feature builder fills, the GP-UKF perturbs and `gripforce inspect` names.
struct GpInputLayout {
  std::array<GpInput, kGpMaxLayoutInputs> input{};
  std::size_t dims = 0;
};

/// How the GP inputs are built from a cycle (shared by training and run time: estimators/gp_features.hpp).
struct GpFeatureConfig {
  EstimatorKind kind = EstimatorKind::kGp2;      ///< kGp2: (q, Γ); kGp3: (q, Γ, q̇)
  bool coupling_compensation = false;            ///< position input q_m − c·q_wrist instead of q_m
  std::array<double, kJaws> coupling_rad_rad{};  ///< c per jaw [rad/rad] (used if coupling_compensation)
  bool wrist_input = false;                      ///< append the wrist motor position as an input
  RestInput rest_input = RestInput::kNone;       ///< append this rest input as the last input
  double rest_travel_rad = 0.0;                  ///< its L or S [rad], in (0, kGpMaxRestTravelRad]; 0 if none
  InstrumentMap instrument{};                    ///< the motor map trained with (must match [protocol])
  VelocityFilterConfig velocity{};               ///< GP3's q̇_m filter (same in training and at run time)

  /// (q, Γ), then q̇ (GP3), then q_wrist (wrist_input), then the rest input (last).
  [[nodiscard]] GpInputLayout layout() const noexcept {
    GpInputLayout l;
    l.input[l.dims++] = GpInput::kPosition;
    l.input[l.dims++] = GpInput::kTorque;
    if (kind == EstimatorKind::kGp3) l.input[l.dims++] = GpInput::kVelocity;
    if (wrist_input) l.input[l.dims++] = GpInput::kWrist;
    if (rest_input != RestInput::kNone)
      l.input[l.dims++] = rest_input == RestInput::kPlay ? GpInput::kRestPlay : GpInput::kRestTorque;
    return l;
  }
  [[nodiscard]] std::size_t dims() const { return layout().dims; }
  /// dims() fits kGpMaxDims (GP3 + wrist input + rest input does not).
  [[nodiscard]] bool fitsMaxDims() const { return dims() <= kGpMaxDims; }
};

/// Hyperparameters in the standardised space.
struct GpHyper {
  GpVector length_scale{};  ///< ℓ_d per input (dimensionless)
  double signal_sd = 0.3;   ///< σ_f (dimensionless)
  double noise_sd = 0.6;    ///< σ_n (dimensionless)
};

/// Standardisation of inputs and output (population mean and standard deviation of the training set).
struct GpStandardisation {
  GpVector input_mean{};   ///< μ_x per input [SI unit of the input]
  GpVector input_scale{};  ///< s_x per input [SI unit of the input], > 0
  double output_mean_n = 0.0;
  double output_scale_n = 1.0;  ///< s_y [N], > 0
};

/// Probe: an input with the mean and σ the model gave when it was frozen; recomputed at load.
struct GpProbe {
  GpVector input{};      ///< raw input [SI units]
  double mean_n = 0.0;   ///< predictive mean [N]
  double sigma_n = 0.0;  ///< predictive σ of the true force [N] (GpPrediction::sigma_n)
};

/// One jaw's trained GP.
struct GpJawModel {
  std::size_t dims = 2;  ///< input dimension D
  GpHyper hyper{};
  GpStandardisation norm{};
  GpVector range_min{};          ///< smallest raw training input per dimension [SI]
  GpVector range_max{};          ///< largest raw training input per dimension [SI]
  double range_margin = 0.1;     ///< OOD if an input is beyond the range by more than this fraction of it
  double ood_latent_sd_n = 0.0;  ///< OOD if the latent σ exceeds this [N]
  /// σ of the true force (the wire's σ, docs/gp.md "Honest σ"): s_y·κ·√(var_f + σ_m²), where
  /// σ_m² = max(0, σ_n² − (sensor_noise_sd_n / s_y)²) is the part of the GP's noise that is model error, not
  /// sensor noise. The defaults (κ = 1, no sensor noise) count all of σ_n as model error: the measured-force
  /// σ.
  double sigma_scale = 1.0;              ///< κ, calibrated by blocked cross-validation at training [-]
  double sensor_noise_sd_n = 0.0;        ///< σ of the training targets' own sensor noise [N] (≥ 0)
  double log_marginal_likelihood = 0.0;  ///< of the standardised targets at hyper (GPML Eq. 2.30)
  double train_rmse_n = 0.0;             ///< RMS of (mean − target) over the training set [N]
  std::vector<double> inputs;            ///< N×D raw training inputs, row-major [SI]
  std::vector<double> targets;           ///< N raw training targets [N]
  std::vector<double> alpha;             ///< N: α = K⁻¹ y_s (GPML Alg. 2.1 line 3)
  std::vector<double> chol;              ///< N(N+1)/2: Cholesky factor L of K, lower triangle packed by rows
  std::vector<GpProbe> probes;           ///< at most kGpMaxProbes

  [[nodiscard]] std::size_t size() const { return targets.size(); }
};

/// Where a model came from.
struct GpProvenance {
  std::array<std::uint8_t, 32> source_sha256{};  ///< SHA-256 of the training log (several: of their digests)
  std::int64_t created_unix_s = 0;               ///< creation time [s since the Unix epoch]
  std::string tool_version;                      ///< gripforce version that trained it
  std::string instrument;                        ///< instrument name (free text)
  std::string source_name;                       ///< training log file name, or "N logs: a, b, ..."
};

/// A whole frozen model: both jaws of one instrument.
struct GpModel {
  GpFeatureConfig features{};
  GpProvenance provenance{};
  std::array<GpJawModel, kJaws> jaws{};
};

}  // namespace gripforce::est
