// SPDX-License-Identifier: MIT
#include "tools/eval_report.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

using namespace gripforce;
using cli::ReportCycles;
using cli::ReportSeries;

namespace {

// `n` cycles of 1 ms; truth given per cycle (both jaws alike); one series with estimate = truth + error[k].
struct Fixture {
  ReportCycles cycles;
  std::vector<ReportSeries> series;
  Fixture(const std::vector<double>& truth, const std::vector<double>& error, double sigma) {
    const std::size_t n = truth.size();
    ReportSeries s;
    s.label = "gp2";
    s.kind = est::EstimatorKind::kGp2;
    for (std::size_t k = 0; k < n; ++k) {
      cycles.time_us.push_back(static_cast<std::int64_t>(k) * 1000);
      cycles.sequence.push_back(static_cast<std::uint8_t>(k));
      cycles.inputs.emplace_back();
      cycles.truth_n.push_back({truth[k], truth[k]});
      cycles.sensor_n.push_back({truth[k] + 0.01, std::numeric_limits<double>::quiet_NaN()});
      cli::EstimateRow row;
      row.sequence = static_cast<std::uint8_t>(k);
      for (auto& jaw : row.jaw)
        jaw = drv::ForceEstimate{truth[k] + error[k],      sigma, row.sequence, est::est_flags::kValid,
                                 est::EstimatorKind::kGp2, 0};
      s.rows.push_back(row);
    }
    s.present.assign(n, true);
    series.push_back(s);
  }
};

}  // namespace

TEST(EvalReport, zeroForceCyclesKeepsOnlyLongRuns) {
  // 3 near-zero cycles, a grip, 5 near-zero cycles, NaN, 2 zero cycles.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<double> t = {0.0, 0.01, -0.04, 1.0, 0.0, 0.0, 0.05, 0.0, 0.0, nan, 0.0, 0.0};
  const std::vector<bool> zero = cli::zeroForceCycles(t, 3);
  const std::vector<bool> want = {true, true, true, false, true, true, true, true, true, false, false, false};
  EXPECT_EQ(zero, want);
  // A higher threshold (a measured truth): the grip's 1 N is still not zero, 0.5 N noise would be.
  const std::vector<double> noisy = {0.3, -0.4, 0.2, 1.0, 0.1};
  EXPECT_EQ(cli::zeroForceCycles(noisy, 3, 0.5), (std::vector<bool>{true, true, true, false, false}));
}

TEST(EvalReport, chi2OneProbabilityMatchesTheNormalTails) {
  EXPECT_NEAR(cli::chi2OneProbability(0.0, 1.0), 0.682689, 1e-6);  // |z| < 1
  EXPECT_NEAR(cli::chi2OneProbability(0.0, 9.0), 0.997300, 1e-6);  // |z| < 3
  EXPECT_DOUBLE_EQ(cli::chi2OneProbability(0.0, std::numeric_limits<double>::infinity()), 1.0);
}

TEST(EvalReport, calibratedGaussianErrorsAreCloseToChi2) {
  std::mt19937 rng(7);
  std::normal_distribution<double> z(0.0, 0.2);
  const std::size_t n = 100000;
  std::vector<double> truth(n, 1.0), error(n);
  for (double& e : error) e = z(rng);
  const Fixture f(truth, error, 0.2);
  const cli::Report r = cli::buildReport(f.cycles, f.series);
  const cli::JawReport& x = r.series[0][0];
  EXPECT_EQ(x.chi2_count, n);
  EXPECT_NEAR(x.chi2_mean, 1.0, 0.02);
  EXPECT_LT(x.chi2_distance, 0.02);
  EXPECT_NEAR(x.error.within_3sigma, 0.9973, 0.001);
  // σ twice too large: e²/σ² is a quarter of χ²(1), far from it.
  const Fixture wide(truth, error, 0.4);
  const cli::Report w = cli::buildReport(wide.cycles, wide.series);
  EXPECT_NEAR(w.series[0][0].chi2_mean, 0.25, 0.01);
  EXPECT_GT(w.series[0][0].chi2_distance, 0.2);
}

TEST(EvalReport, tableOneScoresTheZeroForceRunsAndTheSensorThere) {
  // 300 free cycles (|truth| 0), 300 gripping (2 N), 300 free; the estimate is 0.1 N off everywhere.
  std::vector<double> truth(900, 0.0), error(900, 0.1);
  for (std::size_t k = 300; k < 600; ++k) truth[k] = 2.0;
  const Fixture f(truth, error, 0.1);
  const cli::Report r = cli::buildReport(f.cycles, f.series);
  EXPECT_EQ(r.zero_cycles[0], 600u);  // runs of ≥ 0.2 s = 200 cycles
  EXPECT_EQ(r.series[0][0].zero_estimate.count, 600u);
  EXPECT_NEAR(r.series[0][0].zero_estimate.mean, 0.1, 1e-9);
  EXPECT_EQ(r.zero_sensor[0].count, 600u);
  EXPECT_NEAR(r.zero_sensor[0].max, 0.01, 1e-9);
  EXPECT_EQ(r.zero_sensor[1].count, 0u);  // no sensor on the right jaw
  EXPECT_EQ(r.series[0][0].error.valid, 900u);
  EXPECT_NEAR(r.series[0][0].error.mean_n, 0.1, 1e-9);
}

TEST(EvalReport, missingCyclesOfACaptureAreNotScored) {
  std::vector<double> truth(500, 0.0), error(500, 0.05);
  Fixture f(truth, error, 0.1);
  for (std::size_t k = 0; k < 200; ++k) f.series[0].present[k] = false;
  const cli::Report r = cli::buildReport(f.cycles, f.series);
  EXPECT_EQ(r.series[0][0].outputs, 300u);
  EXPECT_EQ(r.series[0][0].error.valid, 300u);
}
