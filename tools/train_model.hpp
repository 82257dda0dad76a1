// SPDX-License-Identifier: MIT
#pragma once
// The whole GP training pipeline of `gripforce train` as one library call: training logs (already read and
// paired) → features and coupling fit → pooled, decimated training set → farthest-point subset → per-jaw
// hyperparameters and factorisation (estimators/gp_train.hpp) → provenance → a GpModel, with the report lines
// the command prints. The command itself only parses arguments, reads the logs, calls trainGpModel, writes
// the file and prints (tools/cmd_train.cpp). Offline only: links gripforce_training.
#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "estimators/gp_model.hpp"
#include "estimators/gp_train.hpp"
#include "tools/gp_dataset.hpp"
#include "tools/sha256.hpp"

namespace gripforce::cli {

/// How the position input is compensated for the wrist cables (docs/gp.md, "Coupling study").
enum class CouplingMode : std::uint8_t {
  kNone,   ///< the published inputs, q_m
  kFit,    ///< q_m − c·q_wrist with c fitted per jaw by least squares over the training logs
  kFixed,  ///< q_m − c·q_wrist with TrainModelOptions::coupling_rad_rad for both jaws
};

/// How the hyperparameters are chosen (docs/gp.md, "Choosing the hyperparameters").
enum class HyperSearch : std::uint8_t {
  kPaper,               ///< the seed's ℓ = 1.2, σ_f = 0.3, σ_n = 0.6 (est::paperHyper), not searched
  kCrossValidate,       ///< blocked cross-validation from the paper's point (est::selectHyperByBlockedCv)
  kMaximiseLikelihood,  ///< L-BFGS on the log marginal likelihood with random restarts (est::optimiseHyper)
};

/// Everything `gripforce train` decides besides the logs. Defaults are the command's.
struct TrainModelOptions {
  est::EstimatorKind kind = est::EstimatorKind::kGp2;  ///< kGp2 or kGp3
  bool wrist_input = false;                            ///< the wrist motor position as one more input
  est::RestInput rest_input = est::RestInput::kNone;   ///< the rest input as the last input (gp_features.hpp)
  double rest_travel_rad = 0.0;  ///< its L or S, (0, kGpMaxRestTravelRad] [rad]; 0: the kind's default
  CouplingMode coupling = CouplingMode::kFit;
  double coupling_rad_rad = 0.0;  ///< c of CouplingMode::kFixed [rad/rad], finite
  HyperSearch hyper = HyperSearch::kCrossValidate;
  std::size_t max_points = 500;   ///< training points per jaw, 2..kGpMaxPoints (farthest-point subset beyond)
  std::size_t decimate = 0;       ///< keep every K-th labelled cycle of each log; 0: to 10 Hz
  int restarts = 5;               ///< random restarts of kMaximiseLikelihood
  std::uint64_t seed = 1;         ///< seed of those restarts
  double range_margin = 0.1;      ///< OOD margin beyond the training range, fraction of the range
  double ood_cv_quantile = 0.99;  ///< OOD above this quantile of the blocked-CV latent σ (≥ 1: box only)
  bool calibrate_sigma = true;    ///< κ by blocked CV (est::calibrateJaw); false: κ = 1
  double sigma_coverage = 0.995;  ///< the blocked-CV ±3σ share κ is set to reach
  std::string instrument = "unnamed";  ///< instrument name stored in the model
  std::string tool_version;            ///< gripforce version stored in the model
  std::int64_t created_unix_s = 0;     ///< creation time stored in the model [s since the Unix epoch]
};

/// The training logs as read: one path, recording and file digest each, in the order given.
struct TrainingInput {
  std::vector<std::string> paths;  ///< as given (their base names go into the provenance and the report)
  TrainingLogs logs;               ///< loadTrainingLogs(paths)
  std::vector<Sha256> digests;     ///< sha256File of each path
  drv::ProtocolConfig protocol;  ///< the map the logs were read with; its instrument map goes into the model
};

/// Reads and pairs every log with `protocol` (a site's map: `train -c`, loaded as gripforced loads it) and
/// hashes its file. Throws std::runtime_error naming the file.
[[nodiscard]] TrainingInput readTrainingInput(const std::vector<std::string>& paths,
                                              const drv::ProtocolConfig& protocol = {});

/// Optional live output while a model trains (every member may be empty).
struct TrainModelHooks {
  /// Each report line about the training set (per log, pooled) as soon as it is known, before the slow
  /// search; the lines about the model follow only in TrainedModel::report.
  std::function<void(const std::string& line)> report;
  std::function<void(const std::string& line)> warning;  ///< each warning (also in TrainedModel::warnings)
  /// Hyperparameter search progress of one jaw (0 = left); lml is the negated CV score for kCrossValidate.
  std::function<void(std::size_t jaw, const est::GpTrainProgress& progress)> progress;
};

/// A trained, not yet written, model.
struct TrainedModel {
  est::GpModel model;
  std::size_t decimate = 1;         ///< the decimation used
  std::vector<std::string> report;  ///< what `gripforce train` prints on stdout before "wrote", in order
  std::size_t dataset_lines = 0;    ///< the first lines of report, the ones passed to TrainModelHooks::report
  std::vector<std::string> warnings;  ///< e.g. a jaw whose measured force is constant
};

/// The pipeline above. Throws std::invalid_argument with a message naming the problem: bad options, the same
/// log twice, fewer than 2 samples after decimation, or a jaw whose training fails ("left jaw: ...").
/// Deterministic: the same input and options give the same model, bit for bit.
[[nodiscard]] TrainedModel trainGpModel(const TrainingInput& input, const TrainModelOptions& options,
                                        const TrainModelHooks& hooks = {});

// ---- --estimator auto ----------------------------------------------------------------------------------

/// GP3 is chosen only if its summed blocked-CV RMSE is more than this fraction below GP2's; otherwise GP2
/// (two inputs: no velocity filter to tune, a 2-D σ table, no extrapolation in speed; the seed paper's
/// choice). docs/gp.md, "Choosing the estimator", says why 2 %.
inline constexpr double kAutoGp3Margin = 0.02;

/// One candidate's blocked-CV score (est::blockedCvRmseN of its final hyperparameters, per jaw).
struct EstimatorScore {
  est::EstimatorKind kind = est::EstimatorKind::kGp2;
  std::array<double, est::kJaws> cv_rmse_n{};  ///< held-out RMSE per jaw [N]
  std::array<bool, est::kJaws> votes{};  ///< the jaw has a measured force (not one constant): it is counted
};

/// Scores a trained GP2/GP3 model: blocked CV with `folds` contiguous folds of each jaw's training points.
[[nodiscard]] EstimatorScore scoreByBlockedCv(const est::GpModel& model, std::size_t folds);

/// The rule of --estimator auto on two scores (GP2's, GP3's): GP3 if the sum of its cv_rmse_n over the jaws
/// that vote in both is below (1 − kAutoGp3Margin) × GP2's sum, else GP2 (also if no jaw votes). `reason`
/// says which, by how much and by what rule, as one line.
struct EstimatorChoice {
  est::EstimatorKind kind = est::EstimatorKind::kGp2;
  double gp2_n = 0.0, gp3_n = 0.0;  ///< the two sums [N]
  std::string reason;
};
[[nodiscard]] EstimatorChoice chooseEstimator(const EstimatorScore& gp2, const EstimatorScore& gp3);

/// `gripforce train --estimator auto`: trainGpModel for GP2 and for GP3 with `options` otherwise the same
/// (its kind is ignored), each scored by scoreByBlockedCv with the folds --hyper cv uses, whatever
/// options.hyper is; returns the chosen candidate, whose report gains one line per candidate and jaw and the
/// choice's line. The training-set lines go to hooks.report once (GP2's), warnings once.
[[nodiscard]] TrainedModel trainBestGpModel(const TrainingInput& input, const TrainModelOptions& options,
                                            const TrainModelHooks& hooks = {});

}  // namespace gripforce::cli
