// SPDX-License-Identifier: MIT
#pragma once
// Offline GP training, library gripforce_training (allocates freely; never on the real-time path, and never
// linked into gripforced): the kernel matrix of the training set, the exact log marginal likelihood with its
// analytic gradient (GPML Alg. 2.1 and Eq. 5.9), hyperparameter optimisation by L-BFGS with box bounds and
// random restarts (NLopt), subset selection, coupling fit, and the assembly of a GpJawModel with its probes.
// The kernel and the standardisation are those of estimators/gp_kernel.hpp.
#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "estimators/gp_kernel.hpp"
#include "estimators/gp_model.hpp"

namespace gripforce::est {

/// The seed paper's hyperparameters (RA-L 2017 §III-A): ℓ = 1.2 on every input, σ_f = 0.3, σ_n = 0.6.
[[nodiscard]] GpHyper paperHyper(std::size_t dims);

/// Box bounds of the optimisation, on the standardised-space hyperparameters.
struct GpHyperBounds {
  double length_min = 1e-2, length_max = 1e2;  ///< ℓ_d
  double signal_min = 1e-2, signal_max = 1e2;  ///< σ_f
  double noise_min = 1e-3, noise_max = 1e1;    ///< σ_n
};

struct GpTrainConfig {
  bool optimize = true;         ///< false: keep `initial` (e.g. paperHyper)
  bool cross_validate = false;  ///< true: selectHyperByBlockedCv from `initial` (overrides `optimize`)
  std::size_t cv_folds = 5;     ///< contiguous blocks of the (time-ordered) training points
  GpHyper initial{};            ///< the first start of the optimisation; the fixed values if !optimize
  GpHyperBounds bounds{};
  int restarts = 5;  ///< random starts after the first (uniform in the log box): restarts + 1 starts in all,
                     ///< as scikit-learn's n_restarts_optimizer
  int threads = 0;  ///< threads running the starts; 0: std::thread::hardware_concurrency() (≤ restarts + 1)
  std::uint64_t seed = 1;     ///< restart generator seed: training is deterministic
  int max_evaluations = 300;  ///< per start
  double range_margin = 0.1;  ///< OOD range margin, fraction of the training range
  /// OOD if the latent σ exceeds this quantile of the held-out latent σ of the blocked CV (calibrateJaw);
  /// ≥ 1 disables that test (only the range box flags).
  double ood_cv_quantile = 0.99;
  /// σ of the targets' own sensor noise [N] (cli::whiteNoiseSd of the training logs' force), the part of
  /// σ_n that is not uncertainty of the true force; 0 counts all of σ_n as model error.
  double sensor_noise_sd_n = 0.0;
  bool calibrate_sigma = true;    ///< false: κ = 1 (the GP's own σ of the true force)
  double sigma_coverage = 0.995;  ///< blocked-CV share of targets within ±3σ that κ is set to reach
  std::size_t probes = 8;         ///< probe inputs stored (≤ kGpMaxProbes)
};

struct GpTrainProgress {
  int start = 0;          ///< 0 = initial point, 1.. = restarts
  int evaluations = 0;    ///< this start
  double lml = 0.0;       ///< current value
  double best_lml = 0.0;  ///< best so far over all starts
};
using GpProgressFn = std::function<void(const GpTrainProgress&)>;

/// Standardised inputs (N×D) and targets (standardisedInput, standardisedTarget of gp_kernel.hpp; the
/// standardisation from computeStandardisation).
void standardise(const std::vector<double>& inputs, const std::vector<double>& targets, std::size_t dims,
                 const GpStandardisation& norm, Eigen::MatrixXd& xs, Eigen::VectorXd& ys);

/// K(X, X) of the SE-ARD kernel (seKernel) plus σ_n² I on standardised inputs xs (N×D).
[[nodiscard]] Eigen::MatrixXd kernelMatrix(const Eigen::MatrixXd& xs, const GpHyper& hyper);

/// Hyperparameters as the optimisation vector θ = (log ℓ_1..log ℓ_D, log σ_f, log σ_n) and back.
[[nodiscard]] Eigen::VectorXd toLogParams(const GpHyper& hyper, std::size_t dims);
[[nodiscard]] GpHyper fromLogParams(const Eigen::VectorXd& theta);

/// log p(y | X, θ) = −½ yᵀα − Σ log L_ii − (N/2) log 2π (GPML Eq. 2.30, Alg. 2.1 line 7). If grad is given it
/// receives ∂/∂θ (GPML Eq. 5.9: ½ tr((ααᵀ − K⁻¹) ∂K/∂θ_j)) over θ of toLogParams. Returns −∞ if K is not
/// positive definite.
[[nodiscard]] double logMarginalLikelihood(const Eigen::MatrixXd& xs, const Eigen::VectorXd& ys,
                                           const GpHyper& hyper, Eigen::VectorXd* grad = nullptr);

/// Maximises the LML from config.initial and config.restarts random starts (restarts + 1 L-BFGS runs, spread
/// over config.threads threads); returns the best hyperparameters and their LML in best_lml, the lowest start
/// index on a tie. The start points are drawn in start order from config.seed before any run, so the result
/// does not depend on the number of threads. `progress` is called from the worker threads, one call at a
/// time.
[[nodiscard]] GpHyper optimiseHyper(const Eigen::MatrixXd& xs, const Eigen::VectorXd& ys,
                                    const GpTrainConfig& config, double& best_lml,
                                    const GpProgressFn& progress = {});

/// Mean negative log predictive density of each contiguous block of rows under a GP trained on the other
/// blocks, over standardised targets (measurement noise included): 0.5 log 2πv + 0.5 (y − μ)²/v. +∞ if a
/// kernel matrix is not positive definite. Rows must be in time order: whole blocks are held out, so points
/// correlated in time with a held-out one are not in its training set.
[[nodiscard]] double blockedCvScore(const Eigen::MatrixXd& xs, const Eigen::VectorXd& ys,
                                    const GpHyper& hyper, std::size_t folds);

/// Both figures of one blocked cross-validation (the folds of blockedCvScore, computed once).
struct GpCvScore {
  double nlpd = 0.0;  ///< blockedCvScore: mean negative log predictive density, standardised targets
  double rmse = 0.0;  ///< RMS of the held-out mean's error, standardised targets (× s_y: newtons)
};

/// blockedCvScore with the held-out RMSE beside it; both +∞ where blockedCvScore is.
[[nodiscard]] GpCvScore blockedCv(const Eigen::MatrixXd& xs, const Eigen::VectorXd& ys, const GpHyper& hyper,
                                  std::size_t folds);

/// Held-out RMSE [N] of a trained jaw by blockedCv of its own (time-ordered) training points under its own
/// hyperparameters and standardisation: how well those hyperparameters predict stretches of the recording
/// they were not fitted to, in the force's unit (`gripforce train --estimator auto`, docs/gp.md).
[[nodiscard]] double blockedCvRmseN(const GpJawModel& jaw, std::size_t folds);

/// One held-out point of a blocked cross-validation (standardised units).
struct GpCvPoint {
  double error = 0.0;       ///< target − held-out mean
  double latent_var = 0.0;  ///< held-out latent variance var_f (σ_n² not included)
};

/// blockedCv, also handing out every held-out point (in training order) when `points` is given.
[[nodiscard]] GpCvScore blockedCv(const Eigen::MatrixXd& xs, const Eigen::VectorXd& ys, const GpHyper& hyper,
                                  std::size_t folds, std::vector<GpCvPoint>* points);

/// What calibrateJaw found, for the training report.
struct GpCalibration {
  double sigma_scale = 1.0;      ///< κ
  double coverage_before = 0.0;  ///< CV share within ±3σ with κ = 1 (0..1)
  double coverage_after = 0.0;   ///< ... with the calibrated κ
  double ood_latent_sd_n = 0.0;  ///< the OOD threshold set [N]
  std::size_t points = 0;        ///< held-out points used
};

/// Calibrates a trained jaw by blocked CV of its own points under its hyperparameters (docs/gp.md, "Honest
/// σ"). Each held-out target y_i = f_i + ε_i is scored with σ_i² = κ²(var_f,i + σ_m²) + σ_s², σ_s the
/// sensor noise and σ_m² = σ_n² − σ_s²; κ is the smallest value putting config.sigma_coverage of the points
/// within ±3σ_i (each point's own κ_i² = max(0, e_i²/9 − σ_s²)/(var_f,i + σ_m²), then their quantile),
/// bounded to [kMinSigmaScale, kMaxSigmaScale]. The OOD threshold is the config.ood_cv_quantile of the
/// held-out latent σ: an input whose latent σ exceeds what held-out stretches of its own training recording
/// showed is unlike all of them. Sets jaw.sigma_scale, jaw.sensor_noise_sd_n and jaw.ood_latent_sd_n.
GpCalibration calibrateJaw(GpJawModel& jaw, const GpTrainConfig& config);

/// The nearest-rank q-quantile of v (sorts v): the smallest value with at least a fraction q of the values at
/// or below it; v[0] for q <= 0. The one quantile rule of κ, the OOD threshold and eval's p99. v not empty.
[[nodiscard]] double nearestRankQuantile(std::vector<double>& v, double q);
/// κ never goes below this: a tenth of the GP's own σ is the least a model may claim from its CV.
inline constexpr double kMinSigmaScale = 0.1;
inline constexpr double kMaxSigmaScale = 100.0;

/// Hyperparameters by blocked cross-validation. The LML treats the training points as independent, but
/// 10 Hz samples of a few grasps are not: it then prefers length scales short enough to memorise each grasp,
/// which generalise badly (docs/gp.md, "Choosing the hyperparameters"). This instead minimises
/// blockedCvScore by coordinate search in log space from config.initial: each of ℓ_1..ℓ_D, σ_f, σ_n in turn
/// is tried at ×¼, ×½, ×2, ×4 (within config.bounds), the best kept; up to 4 sweeps, until none improves.
/// best_score receives the chosen point's score.
[[nodiscard]] GpHyper selectHyperByBlockedCv(const Eigen::MatrixXd& xs, const Eigen::VectorXd& ys,
                                             const GpTrainConfig& config, double& best_score,
                                             const GpProgressFn& progress = {});

/// Greedy farthest-point subset of at most max_points rows (in standardised input space, first row first):
/// covers the whole input range, which a plain stride would not for long rests and short grasps.
[[nodiscard]] std::vector<std::size_t> selectSubset(const std::vector<double>& inputs, std::size_t dims,
                                                    const GpStandardisation& norm, std::size_t max_points);

/// Wrist motion (RMS about its mean) below which fitCoupling() returns 0: 0.01 rad is ~100 counts of a 16-bit
/// encoder, and about 1 % of the wrist's range, where the coupled jaw motion is lost in the cable stretch.
inline constexpr double kMinWristRmsRad = 0.01;

/// Least-squares slope c of q_jaw on q_wrist (q_jaw ≈ a + c·q_wrist) [rad/rad]; 0 if the wrist moved less
/// than kMinWristRmsRad RMS (held still), where the slope would fit encoder noise.
[[nodiscard]] double fitCoupling(const std::vector<double>& q_jaw_rad,
                                 const std::vector<double>& q_wrist_rad);

/// Trains one jaw on raw inputs (N×D row-major) and targets [N]; N ≤ kGpMaxPoints. Throws
/// std::invalid_argument on bad data (sizes, non-finite values, too many points).
/// The model is calibrated (calibrateJaw); `calibration`, if given, receives what that found.
[[nodiscard]] GpJawModel trainJaw(const std::vector<double>& inputs, const std::vector<double>& targets,
                                  std::size_t dims, const GpTrainConfig& config,
                                  const GpProgressFn& progress = {}, GpCalibration* calibration = nullptr);

}  // namespace gripforce::est
