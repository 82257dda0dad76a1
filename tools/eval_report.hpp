// SPDX-License-Identifier: MIT
#pragma once
// The evaluation report of `gripforce eval --out DIR`: several estimators (or a capture of gripforced's
// output) over one log or several pooled, scored per jaw with the seed's tables (RA-L 2017: Table I zero
// force, Table II accuracy, Table III χ² calibration), written as report.md, summary.json, predictions.csv,
// chi2_hist.csv and PNG figures drawn by gnuplot.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "drivers/protocol.hpp"
#include "estimators/estimator.hpp"
#include "tools/evaluation.hpp"

namespace gripforce::cli {

/// A cycle counts towards Table I (zero force) when |truth| ≤ this (the default of --zero-force-n: a
/// noise-free truth; a measured one needs a threshold above the sensor's noise) [N] ...
inline constexpr double kZeroForceN = 0.05;
/// ... for a contiguous run of at least this long (free motion, not a grip passing through zero) [s].
inline constexpr double kZeroForceMinS = 0.2;
/// Table III: the e²/σ² histogram has bins this wide over [0, kChi2HistMax), plus one bin above.
inline constexpr double kChi2BinWidth = 0.1;
inline constexpr double kChi2HistMax = 10.0;
inline constexpr std::size_t kChi2Bins = 100;
static_assert(kChi2Bins * kChi2BinWidth == kChi2HistMax, "the bins tile [0, kChi2HistMax)");

/// One estimator's outputs on the report's cycles (the offline replay's, one per emitted cycle).
struct ReportSeries {
  std::string label;   ///< column prefix and table name: "gp2", "gp2_capture"
  std::string source;  ///< "offline" or "capture FILE"
  est::EstimatorKind kind = est::EstimatorKind::kNone;
  std::string model_path;  ///< empty: none (dynamic_ukf)
  std::string model_sha256;
  std::vector<EstimateRow> rows;  ///< per report cycle
  std::vector<bool> present;      ///< per report cycle: an output exists (a capture may miss cycles)
};

/// What every series is scored on.
struct ReportCycles {
  std::vector<std::int64_t> time_us;   ///< per cycle: output time [µs, log clock]
  std::vector<std::uint8_t> sequence;  ///< per cycle: input sequence number
  std::vector<CycleInputRow> inputs;   ///< per cycle: the estimator's input (first offline series)
  std::vector<std::array<double, drv::kJawCount>> truth_n;           ///< per cycle; NaN = none [N]
  std::vector<std::array<double, drv::kJawCount>> truth_noise_sd_n;  ///< per cycle: TruthRow::noise_sd_n [N]
  std::vector<std::array<double, drv::kJawCount>> sensor_n;  ///< the log's force-sensor reading; NaN [N]
  std::int64_t start_us = 0;                                 ///< the (first) log's first frame [µs]
  /// Several logs pooled: the first cycle of each log (empty or {0}: one log). time_us is then one
  /// timeline: each later log is shifted to start one period after the previous log's last cycle.
  std::vector<std::size_t> log_begin;
  double period_s = 1e-3;             ///< nominal control period [s]
  double zero_force_n = kZeroForceN;  ///< Table I threshold on |truth| [N]
};

/// Per series and jaw: everything report.md and summary.json print.
struct JawReport {
  JawErrorStats error;           ///< Table II, RMSE, ±3σ coverage (over valid outputs with truth)
  std::uint64_t outputs = 0;     ///< cycles with an output
  std::uint64_t stale = 0;       ///< of which flagged stale
  std::uint64_t ood = 0;         ///< of which flagged out of distribution
  AbsStats zero_estimate;        ///< Table I: |estimate| on the zero-force cycles (valid outputs)
  std::uint64_t chi2_count = 0;  ///< valid outputs with truth and σ > 0
  double chi2_mean = 0.0;        ///< mean e²/σ² (σ: scoringSigmaN; 1 when calibrated)
  double chi2_distance = 0.0;    ///< Table III: total variation distance to χ²(1) on the bins (0..1)
  std::array<double, kChi2Bins + 1> chi2_hist{};  ///< share of samples per bin (last: ≥ kChi2HistMax)
};

struct Report {
  std::vector<std::array<JawReport, drv::kJawCount>> series;  ///< per ReportSeries
  std::array<std::uint64_t, drv::kJawCount> zero_cycles{};    ///< cycles in zero-force runs
  std::array<AbsStats, drv::kJawCount> zero_sensor{};         ///< Table I: |sensor reading| there
  std::array<std::vector<bool>, drv::kJawCount> zero;         ///< per cycle: in a zero-force run
};

/// The cycles of runs of at least `min_cycles` consecutive cycles with |truth| ≤ threshold_n (NaN ends a
/// run).
[[nodiscard]] std::vector<bool> zeroForceCycles(const std::vector<double>& truth_n, std::size_t min_cycles,
                                                double threshold_n = kZeroForceN);
/// The χ²(1) probability of [lo, hi) (lo, hi ≥ 0; hi may be +inf).
[[nodiscard]] double chi2OneProbability(double lo, double hi);
/// Scores every series on the cycles.
[[nodiscard]] Report buildReport(const ReportCycles& cycles, const std::vector<ReportSeries>& series);

/// What report.md and summary.json record besides the numbers.
struct ReportLog {
  std::string path, sha256;
  std::size_t cycles = 0;  ///< its output cycles in the report
};

struct ReportContext {
  std::string command;                       ///< the command line, shell-quoted
  std::vector<ReportLog> logs;               ///< in the order pooled (ReportCycles::log_begin)
  std::string truth_source;                  ///< what the truth is (a truth CSV, the sensor frames)
  std::string capture_path, capture_sha256;  ///< --forces, or empty
  std::string alignment;                     ///< the alignment line of a capture, or empty
  bool figures = true;                       ///< draw the PNGs (false: eval --no-figures)
};

/// Writes report.md, summary.json, predictions.csv, chi2_hist.csv and figures/*.png into `dir` (which must
/// exist). Figures need gnuplot: without it they are skipped, said in report.md, and `figures_error` says
/// why. Throws std::runtime_error("path: ...") when a file cannot be written.
void writeReport(const std::string& dir, const ReportContext& context, const ReportCycles& cycles,
                 const std::vector<ReportSeries>& series, const Report& report, std::string& figures_error);

}  // namespace gripforce::cli
