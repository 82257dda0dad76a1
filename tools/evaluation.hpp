// SPDX-License-Identifier: MIT
#pragma once
// Offline evaluation: run an estimator over a log exactly as gripforced does (the daemon's own cycle
// engine), or read the force frames gripforced wrote into a capture, and score either
// against the truth with the statistics of the seed's Table II (mean, SD, 99th percentile and maximum of the
// absolute error).
#include <array>
#include <cmath>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "daemon/daemon_config.hpp"
#include "drivers/candump_log.hpp"
#include "drivers/protocol.hpp"
#include "estimators/estimator.hpp"

namespace gripforce::cli {

/// One output cycle: both jaws' force frames and what they decode to.
struct EstimateRow {
  std::uint8_t sequence = 0;                             ///< input cycle sequence number
  std::int64_t time_us = 0;                              ///< log time of the output [µs since the epoch]
  std::array<drv::ForceEstimate, drv::kJawCount> jaw{};  ///< decoded left, right
  std::array<drv::CanFrame, drv::kJawCount> frames{};    ///< as sent (0x210, 0x211)
};

/// Latest log time replayOffline accepts: the engine's clock is int64 nanoseconds, and its deadlines lie up
/// to an hour beyond the last frame (≈ 9.2e9 s since the epoch, the year 2262) [µs].
inline constexpr std::int64_t kMaxReplayTimeUs = INT64_MAX / 1000 - std::int64_t{3'600'000'000};

/// The estimator's input of one output cycle: what step() got, or nothing (a stale or inconsistent cycle,
/// not estimated).
struct CycleInputRow {
  bool estimated = false;  ///< step() ran on `input` for this cycle
  est::CycleInput input{};
};

/// Runs `estimator` (nullptr = none: degraded outputs) over the frames of `records` with the daemon's
/// CycleEngine, the log's timestamps standing in for the clock. Byte 7 (latency) and flag bit5 (overrun) are
/// 0. `inputs`, if given, gets one row per output: the input the estimator stepped on. Throws
/// std::runtime_error for a frame after kMaxReplayTimeUs.
[[nodiscard]] std::vector<EstimateRow> replayOffline(const std::vector<drv::CandumpRecord>& records,
                                                     const daemon::DaemonConfig& config,
                                                     est::Estimator* estimator,
                                                     std::vector<CycleInputRow>* inputs = nullptr);

/// The force frames of a capture, paired by sequence number in order. Frames whose partner never came are
/// counted in `unpaired`.
[[nodiscard]] std::vector<EstimateRow> readCapturedForces(const std::vector<drv::CandumpRecord>& records,
                                                          const drv::ProtocolConfig& protocol,
                                                          std::uint64_t& unpaired);

/// The reference force of one input cycle.
struct TruthRow {
  std::uint8_t sequence = 0;
  std::array<double, drv::kJawCount> force_n{};     ///< left, right [N]
  std::array<double, drv::kJawCount> noise_sd_n{};  ///< σ of the truth's own noise over its log [N]
};

/// The truth CSV of `gripforce sim` (columns seq, force_true_l_n, force_true_r_n), with setTruthNoise. Throws
/// "path:line: ...".
[[nodiscard]] std::vector<TruthRow> readTruthCsv(const std::string& path);
/// The force-sensor frames (0x300) of a log, one row per complete motor cycle that has one, with
/// setTruthNoise.
[[nodiscard]] std::vector<TruthRow> truthFromSensorFrames(const std::vector<drv::CandumpRecord>& records,
                                                          const drv::ProtocolConfig& protocol);

/// σ of the white noise on a sampled signal whose true value is smooth at the sampling rate (a force sensor
/// at 1 kHz): from second differences d_t = y_{t+1} − 2y_t + y_{t−1}, var(d) = 6σ² for white noise, while a
/// smooth signal's own d is O(ḟ̈·dt²). The largest 1 % of |d| (contact steps, glitches) are dropped and the
/// rest's mean square divided by its Gaussian share 0.9248 (E[d²; |d| < 2.576σ_d] = 0.9248·0.99σ_d²).
/// Non-finite samples split the signal into runs; fewer than 10 second differences give 0. 0 for a
/// noise-free (simulated) truth, the sensor's noise (quantisation included) for a measured one [unit of y].
[[nodiscard]] double whiteNoiseSd(std::span<const double> samples);
/// whiteNoiseSd of each jaw's column of consecutive truth rows, written into every row's noise_sd_n.
void setTruthNoise(std::vector<TruthRow>& truth);
/// The σ a valid output's error is scored against: the estimate's σ of the true force combined with the
/// truth's own noise, √(σ² + σ_truth²) (a sensor's truth is the true force plus its noise).
[[nodiscard]] inline double scoringSigmaN(double sigma_n, double truth_noise_sd_n) {
  return std::sqrt(sigma_n * sigma_n + truth_noise_sd_n * truth_noise_sd_n);
}

/// Mean, SD, 99th percentile (nearest rank), maximum and root mean square of a set of non-negative values.
struct AbsStats {
  std::uint64_t count = 0;
  double mean = 0.0, sd = 0.0, p99 = 0.0, max = 0.0, rms = 0.0;
};
/// The statistics of `values` (sorted in place); all zero when empty.
[[nodiscard]] AbsStats absStats(std::vector<double>& values);

/// Table II statistics of |estimate − truth| over the valid outputs of one jaw.
struct JawErrorStats {
  std::uint64_t valid = 0;                ///< outputs with flag bit0 (valid) that matched a truth row
  std::uint64_t invalid = 0;              ///< matched outputs not valid (stale, degraded, ...): not scored
  std::uint64_t out_of_distribution = 0;  ///< valid outputs flagged bit2
  std::uint64_t no_truth = 0;  ///< valid outputs whose truth is NaN (no sensor on that jaw): not scored
  double mean_n = 0.0, sd_n = 0.0, p99_n = 0.0, max_n = 0.0;  ///< of the absolute error [N]
  double rmse_n = 0.0;
  double within_3sigma = 0.0;  ///< fraction of valid outputs with |error| ≤ 3·scoringSigmaN (σ known)
  std::uint64_t beyond_3sigma = 0;      ///< outputs with σ known and |error| > 3·scoringSigmaN
  std::uint64_t beyond_3sigma_ood = 0;  ///< of which flagged out of distribution: caught
  std::uint64_t within_3sigma_ood = 0;  ///< outputs within ±3σ flagged anyway: false flags
  double truth_noise_sd_n = 0.0;        ///< σ of the truth's noise, mean over the scored outputs [N]
  /// Share of the |error| > 3σ outputs the OOD flag caught, and of the others it flagged (0 if none).
  [[nodiscard]] double oodCatchRate() const {
    return beyond_3sigma ? static_cast<double>(beyond_3sigma_ood) / static_cast<double>(beyond_3sigma) : 0.0;
  }
  [[nodiscard]] double oodFalseFlagRate() const {
    const std::uint64_t good = with_sigma - beyond_3sigma;
    return good ? static_cast<double>(within_3sigma_ood) / static_cast<double>(good) : 0.0;
  }
  std::uint64_t with_sigma = 0;  ///< scored outputs with σ known
};

struct Evaluation {
  std::uint64_t outputs = 0;    ///< output cycles offered
  std::uint64_t matched = 0;    ///< of which matched to a truth row by sequence, in order
  std::uint64_t unmatched = 0;  ///< no truth row of that sequence within the next 255 rows
  std::uint64_t truth_rows = 0;
  std::array<JawErrorStats, drv::kJawCount> jaw{};
};

/// Places each output at the index of the reference cycle it answers, or -1. Sequence numbers repeat every
/// 256 cycles and an output stream can have longer gaps (a stalled interface), so the sequence is combined
/// with the output time elapsed since the previous match: of the reference cycles after it with that sequence
/// (256 apart), the one nearest prev + elapsed / period. `reference_seq` must be the consecutive cycles of
/// one log.
[[nodiscard]] std::vector<long> placeOutputs(const std::vector<EstimateRow>& outputs,
                                             const std::vector<std::uint8_t>& reference_seq,
                                             double period_us);

/// placeOutputs against the sequence numbers of `truth`: per output the index of its truth row, or -1.
[[nodiscard]] std::vector<long> matchTruth(const std::vector<EstimateRow>& outputs,
                                           const std::vector<TruthRow>& truth, double period_us);

/// Scores each jaw of the outputs placed on truth rows (`placed[i]`: index into `truth`, or -1 = unmatched).
[[nodiscard]] Evaluation evaluatePlaced(const std::vector<EstimateRow>& outputs,
                                        const std::vector<long>& placed, const std::vector<TruthRow>& truth);
/// Matches outputs to truth rows (matchTruth) and scores each jaw.
[[nodiscard]] Evaluation evaluate(const std::vector<EstimateRow>& outputs, const std::vector<TruthRow>& truth,
                                  double period_us = 1000.0);

/// Alignment of a capture of gripforced's force frames: a captured valid jaw output agrees with the offline
/// replay's when their forces differ by at most this. The daemon's forces equal the offline ones bit for bit
/// (docs/daemon.md); 5 steps of 1e-3 N leave room for a UKF whose state moved after a cycle the live daemon
/// saw stale [N].
inline constexpr double kAlignToleranceN = 0.005;
/// The chosen placement of every segment must agree on at least this share of its valid jaw outputs.
inline constexpr double kAlignMinAgreement = 0.9;
/// ... and every other placement of the segment on at most the chosen one's share minus this.
inline constexpr double kAlignMinSeparation = 0.5;
/// A segment with fewer valid jaw outputs than this is too short to place by its forces: left unmatched.
inline constexpr std::uint64_t kAlignMinCompared = 64;
/// Candidate placements of a segment are scored on its first rows only (the chosen one on all of them).
inline constexpr std::size_t kAlignScoreRows = 2048;

/// Where each row of a capture sits among the rows of the offline replay of the same log (alignCapture).
struct CaptureAlignment {
  std::vector<long> reference_index;  ///< per captured row: index of the reference row it answers, or -1
  std::size_t segments = 0;           ///< runs of captured rows whose spacing the sequence numbers fix
  std::size_t placed_segments = 0;    ///< of which placed (the others were too short: rows unmatched)
  long first_index = -1;              ///< reference index of the first placed captured row
  std::uint64_t compared = 0;         ///< valid captured jaw outputs compared with the reference
  std::uint64_t agreeing = 0;         ///< of which within kAlignToleranceN of it
  double runner_up = 0.0;  ///< highest agreement of any rejected placement of any placed segment (0..1)
  double capture_period_us = 0.0;  ///< median capture-time spacing of consecutive cycles (0 = unknown) [µs]
  std::string error;               ///< non-empty: no trustworthy alignment, and why
};

/// Places a capture's rows on the reference (the offline replay of the log the daemon was fed, same model
/// and configuration), on evidence rather than by assuming the capture began with the log. The capture splits
/// into segments where consecutive rows are < 128 cycles apart by sequence number and by capture time (its
/// clock may be offset or stretched: only its own spacing is used). Within a segment the sequence numbers
/// fix every row relative to the first; the segment's place is chosen among every reference row with the
/// first row's sequence number (after the previous segment) by the share of valid captured jaw outputs
/// whose force agrees with the reference's. Refused (`error`) when the best share is below
/// kAlignMinAgreement (another log, model or configuration) or another placement comes within
/// kAlignMinSeparation (ambiguous), or when nothing could be compared.
[[nodiscard]] CaptureAlignment alignCapture(const std::vector<EstimateRow>& captured,
                                            const std::vector<EstimateRow>& reference);

/// The Table II rows as text (one line per jaw).
[[nodiscard]] std::string formatEvaluation(const Evaluation& e);

/// The per-cycle CSV of `gripforce eval --write-csv`, one row per output cycle: time_us, seq, then per jaw
/// the decoded force, sigma (−1 = unknown) and flags, then the truth each jaw was scored against (matchTruth;
/// an empty cell where the output matched no truth row or the truth is NaN). Throws std::runtime_error("path:
/// ...").
void writeEstimateCsv(const std::string& path, const std::vector<EstimateRow>& outputs,
                      const std::vector<TruthRow>& truth, double period_us);
/// The same with the outputs already placed on truth rows (evaluatePlaced).
void writeEstimateCsv(const std::string& path, const std::vector<EstimateRow>& outputs,
                      const std::vector<long>& placed, const std::vector<TruthRow>& truth);

}  // namespace gripforce::cli
