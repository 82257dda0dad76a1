// SPDX-License-Identifier: MIT
#include "estimators/gp_ukf.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "estimators/gp_estimator.hpp"
#include "estimators/gp_train.hpp"
#include "support/alloc_counter.hpp"
#include "tools/sim/simulator.hpp"

namespace gripforce::est {
namespace {

struct Recording {
  std::vector<CycleInput> inputs;
  std::vector<std::array<double, kJaws>> truth_n;
};

Recording simulate(std::uint64_t seed, double duration_s) {
  cli::sim::SimConfig cfg;
  cfg.seed = seed;
  cfg.duration_s = duration_s;
  cfg.wrist_motion = false;  // the published GP2 inputs are ambiguous under wrist motion (issue 5)
  cli::sim::Simulator sim(cfg);
  cli::sim::SimSample s;
  Recording rec;
  while (sim.next(s)) {
    CycleInput in;
    in.position_rad = s.measured_position_rad;
    in.torque_nm = s.measured_torque_nm;
    in.dt_s = cli::sim::kCycleS;
    rec.inputs.push_back(in);
    rec.truth_n.push_back(s.true_force_n);
  }
  return rec;
}

// GP2 (or GP3) trained the seed's way: 50 s at 10 Hz (500 points per jaw), the seed's hyperparameters, sensor
// forces (with their noise) as targets.
GpModel trainGp(EstimatorKind kind) {
  cli::sim::SimConfig cfg;
  cfg.seed = 11;
  cfg.duration_s = 50.0;
  cfg.wrist_motion = false;
  cli::sim::Simulator sim(cfg);
  cli::sim::SimSample s;
  GpModel model;
  model.features.kind = kind;
  const std::size_t dims = model.features.dims();
  GpFeatureBuilder builder(model.features);
  std::array<std::vector<double>, kJaws> x, y;
  std::array<GpVector, kJaws> f{};
  while (sim.next(s)) {
    CycleInput in;
    in.position_rad = s.measured_position_rad;
    in.torque_nm = s.measured_torque_nm;
    builder.build(in, f);
    if (s.cycle % 100 != 0) continue;
    for (std::size_t j = 0; j < kJaws; ++j) {
      for (std::size_t d = 0; d < dims; ++d) x[j].push_back(f[j][d]);
      y[j].push_back(s.measured_force_n[j]);
    }
  }
  GpTrainConfig tc;
  tc.optimize = false;
  tc.initial = paperHyper(dims);
  for (std::size_t j = 0; j < kJaws; ++j) model.jaws[j] = trainJaw(x[j], y[j], dims, tc);
  return model;
}

struct Fixture {
  GpModel model = trainGp(EstimatorKind::kGp2);
  Recording test = simulate(3, 20.0);
};

const Fixture& fixture() {
  static const Fixture f;
  return f;
}

std::vector<std::array<double, kJaws>> run(Estimator& e, const Recording& rec) {
  std::vector<std::array<double, kJaws>> out;
  CycleOutput o;
  for (const CycleInput& in : rec.inputs) {
    e.step(in, o);
    out.push_back({o[0].force_n, o[1].force_n});
  }
  return out;
}

TEST(GpMeanEvaluator, matchesThePredictorsMean) {
  const GpModel& m = fixture().model;
  GpMeanEvaluator mean;
  std::string err;
  ASSERT_TRUE(mean.load(m.jaws[0], err)) << err;
  GpJawPredictor pred;
  ASSERT_TRUE(pred.load(m.jaws[0], GpVarianceMode::kExact, err)) << err;
  for (double q : {-0.5, 0.0, 0.4, 1.2}) {
    for (double tau : {-0.05, 0.0, 0.03}) {
      GpPrediction p;
      pred.predict({q, tau, 0.0, 0.0}, p);
      EXPECT_NEAR(mean.mean({q, tau, 0.0, 0.0}), p.mean_n, 1e-12) << q << " " << tau;
    }
  }
}

// The seed's qualitative finding (RA-L 2017 §IV, Figs. 6-7): GP2UKF is smoother than GP2, its largest errors
// sit at the force peaks, and there is no clear delay elsewhere. Reproduced here: smoother (≥ 2× less
// step-to-step roughness), no added delay, no loss of mean accuracy. NOT reproduced: a larger error at the
// peaks. On this simulator at 1 kHz GP2's own peak error (≈ 0.8 N with the seed's hyperparameters) dominates
// and the smoothing changes it by < 0.01 N either way (measured for q = 0.03 … 1 N/√s), so the peak errors
// are printed and not asserted (docs/estimators.md).
TEST(GpUkf, smootherThanGp2WithoutDelayOrLostAccuracy) {
  const Fixture& fx = fixture();
  std::string err;
  GpEstimator gp2;
  ASSERT_TRUE(gp2.load(fx.model, GpVarianceMode::kExact, err)) << err;
  GpUkf gp2ukf;
  ASSERT_TRUE(gp2ukf.load(fx.model, GpVarianceMode::kExact, {}, err)) << err;
  EXPECT_EQ(gp2ukf.kind(), EstimatorKind::kGp2Ukf);
  const auto a = run(gp2, fx.test);
  const auto b = run(gp2ukf, fx.test);
  const auto& truth = fx.test.truth_n;
  for (std::size_t j = 0; j < kJaws; ++j) {
    double rough_a = 0.0, rough_b = 0.0, max_truth = 0.0;
    for (std::size_t k = 1; k < truth.size(); ++k) {
      rough_a += (a[k][j] - a[k - 1][j]) * (a[k][j] - a[k - 1][j]);
      rough_b += (b[k][j] - b[k - 1][j]) * (b[k][j] - b[k - 1][j]);
      max_truth = std::max(max_truth, truth[k][j]);
    }
    rough_a = std::sqrt(rough_a / static_cast<double>(truth.size() - 1));
    rough_b = std::sqrt(rough_b / static_cast<double>(truth.size() - 1));
    double peak_a = 0.0, peak_b = 0.0, all_a = 0.0, all_b = 0.0;
    std::size_t n_peak = 0;
    for (std::size_t k = 0; k < truth.size(); ++k) {
      all_a += std::abs(a[k][j] - truth[k][j]);
      all_b += std::abs(b[k][j] - truth[k][j]);
      if (truth[k][j] > 0.8 * max_truth) {
        peak_a += std::abs(a[k][j] - truth[k][j]);
        peak_b += std::abs(b[k][j] - truth[k][j]);
        ++n_peak;
      }
    }
    ASSERT_GT(n_peak, 100u);
    peak_a /= static_cast<double>(n_peak);
    peak_b /= static_cast<double>(n_peak);
    all_a /= static_cast<double>(truth.size());
    all_b /= static_cast<double>(truth.size());
    // Delay: the lag (0-100 ms) that minimises the mean |estimate(t + lag) − truth(t)|.
    const auto best_lag = [&](const std::vector<std::array<double, kJaws>>& e) {
      std::size_t best = 0;
      double best_err = 1e300;
      for (std::size_t lag = 0; lag <= 100; ++lag) {
        double s = 0.0;
        for (std::size_t k = 0; k + lag < truth.size(); ++k) s += std::abs(e[k + lag][j] - truth[k][j]);
        s /= static_cast<double>(truth.size() - lag);
        if (s < best_err) {
          best_err = s;
          best = lag;
        }
      }
      return best;
    };
    const std::size_t lag_a = best_lag(a);
    const std::size_t lag_b = best_lag(b);
    std::printf(
        "jaw %zu: GP2 rough %.4f N/step, mean |e| %.3f, peak |e| %.3f, lag %zu ms; GP2UKF rough %.4f, mean "
        "|e| %.3f, peak |e| %.3f, lag %zu ms\n",
        j, rough_a, all_a, peak_a, lag_a, rough_b, all_b, peak_b, lag_b);
    EXPECT_LT(rough_b, 0.5 * rough_a) << "jaw " << j << ": GP2UKF not smoother";
    EXPECT_LE(lag_b, lag_a + 10) << "jaw " << j << ": visible delay";
    EXPECT_LT(all_b, all_a + 0.02) << "jaw " << j << ": smoothing cost accuracy";
  }
}

TEST(GpUkf, gp3ModelRunsAsGp3UkfOverASimulatedRecording) {
  const Fixture& fx = fixture();
  std::string err;
  const GpModel gp3 = trainGp(EstimatorKind::kGp3);
  GpUkf f;
  ASSERT_TRUE(f.load(gp3, GpVarianceMode::kExact, {}, err)) << err;
  EXPECT_EQ(f.kind(), EstimatorKind::kGp3Ukf);
  GpEstimator g;
  ASSERT_TRUE(g.load(gp3, GpVarianceMode::kExact, err)) << err;
  const auto a = run(g, fx.test);
  const auto b = run(f, fx.test);
  double ea = 0.0, eb = 0.0;
  for (std::size_t k = 0; k < b.size(); ++k) {
    for (std::size_t j = 0; j < kJaws; ++j) {
      ASSERT_TRUE(std::isfinite(b[k][j])) << k;
      ea += std::abs(a[k][j] - fx.test.truth_n[k][j]);
      eb += std::abs(b[k][j] - fx.test.truth_n[k][j]);
    }
  }
  ea /= static_cast<double>(2 * b.size());
  eb /= static_cast<double>(2 * b.size());
  std::printf("GP3 mean |e| %.3f N, GP3UKF mean |e| %.3f N\n", ea, eb);
  EXPECT_LT(eb, ea + 0.02);
}

TEST(GpUkf, stepAndSkipDoNotAllocateAndSkipIsStale) {
  const Fixture& fx = fixture();
  std::string err;
  GpUkf f;
  ASSERT_TRUE(f.load(fx.model, GpVarianceMode::kExact, {}, err)) << err;
  CycleOutput out;
  f.step(fx.test.inputs[0], out);
  test::AllocationScope scope;
  for (std::size_t k = 1; k < 500; ++k) f.step(fx.test.inputs[k], out);
  const double sigma = out[0].sigma_n;
  f.skip(1e-3, out);
  EXPECT_EQ(scope.count(), 0u);
  EXPECT_EQ(out[0].flags & est_flags::kValid, 0);
  EXPECT_NE(out[0].flags & est_flags::kStale, 0);
  EXPECT_GT(out[0].sigma_n, sigma);
}

TEST(GpUkf, rejectsBadConfigAndInput) {
  const Fixture& fx = fixture();
  std::string err;
  GpUkf f;
  GpUkfConfig cfg;
  cfg.input_sd[1] = 0.0;
  EXPECT_FALSE(f.load(fx.model, GpVarianceMode::kExact, cfg, err));
  EXPECT_NE(err.find("input_sd[1]"), std::string::npos);
  CycleOutput out;
  f.step(fx.test.inputs[0], out);  // not loaded: degraded, never valid
  EXPECT_EQ(out[0].flags, est_flags::kDegraded);
  ASSERT_TRUE(f.load(fx.model, GpVarianceMode::kExact, {}, err)) << err;
  CycleInput bad = fx.test.inputs[0];
  bad.torque_nm[2] = std::nan("");
  f.step(bad, out);
  EXPECT_EQ(out[0].flags, est_flags::kDegraded);
  EXPECT_TRUE(std::isfinite(out[0].force_n));
  EXPECT_NE(out[1].flags & est_flags::kValid, 0);
}

}  // namespace
}  // namespace gripforce::est
