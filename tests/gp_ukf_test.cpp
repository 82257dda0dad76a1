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
  cfg.wrist_motion = false;  // the published GP2 inputs are ambiguous under wrist motion (docs/gp.md)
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

TEST(GpJawPredictor, meanOnlyMatchesThePredictorsMean) {
  const GpModel& m = fixture().model;
  std::string err;
  GpJawPredictor mean;  // the sigma points' mean-only evaluation
  ASSERT_TRUE(mean.load(m.jaws[0], GpVarianceMode::kExact, err)) << err;
  GpJawPredictor pred;
  ASSERT_TRUE(pred.load(m.jaws[0], GpVarianceMode::kExact, err)) << err;
  for (double q : {-0.5, 0.0, 0.4, 1.2}) {
    for (double tau : {-0.05, 0.0, 0.03}) {
      GpPrediction p;
      pred.predict({q, tau, 0.0, 0.0}, p);
      EXPECT_NEAR(mean.predictMean({q, tau, 0.0, 0.0}), p.mean_n, 1e-12) << q << " " << tau;
    }
  }
}

// GpUkf's sigma-point weights are ukf.hpp's: the run-time-dimension values equal UnscentedWeights<N>.
template <int N>
void expectSameWeights(const UnscentedParams& p) {
  UnscentedWeights<N> fixed;
  UnscentedScalarWeights scalar;
  ASSERT_TRUE(fixed.compute(p));
  ASSERT_TRUE(scalar.compute(N, p));
  EXPECT_EQ(scalar.lambda, fixed.lambda);
  EXPECT_EQ(scalar.gamma, fixed.gamma);
  EXPECT_EQ(scalar.mean0, fixed.mean(0));
  EXPECT_EQ(scalar.covariance0, fixed.covariance(0));
  for (int i = 1; i < kSigmaPointCount<N>; ++i) {
    EXPECT_EQ(scalar.other, fixed.mean(i)) << N << " " << i;
    EXPECT_EQ(scalar.other, fixed.covariance(i)) << N << " " << i;
  }
}

TEST(UnscentedScalarWeights, equalTheFixedSizeWeightsOfEveryGpInputDimension) {
  for (const UnscentedParams& p :
       {UnscentedParams{}, UnscentedParams{1e-3, 2.0, 0.0}, UnscentedParams{0.5, 2.0, 1.0}}) {
    expectSameWeights<1>(p);
    expectSameWeights<2>(p);
    expectSameWeights<3>(p);
    expectSameWeights<4>(p);
  }
  UnscentedScalarWeights w;
  EXPECT_FALSE(w.compute(2, UnscentedParams{1.0, 2.0, -2.0}));  // n + λ = α²(n + κ) = 0
}

// Mechanism of the peak finding: sigma points spread over the input's uncertainty average the GP mean, so at
// a maximum of the learned map (concave) the average lies below the mean at the measured input, and more so
// the wider the spread (Jensen's inequality). Synthetic data: a force peak of 2 N at Γ = 0.
TEST(GpUkf, sigmaPointAverageFallsBelowTheGpMeanAtAConcavePeak) {
  std::vector<double> x, y;
  for (int i = 0; i <= 40; ++i) {
    for (int k = 0; k <= 4; ++k) {
      const double tau = -0.1 + 0.005 * i;
      x.push_back(0.1 * k);
      x.push_back(tau);
      y.push_back(2.0 * std::exp(-0.5 * (tau / 0.03) * (tau / 0.03)));
    }
  }
  GpTrainConfig tc;
  tc.optimize = false;
  tc.initial = paperHyper(2);
  tc.initial.length_scale = {1.0, 0.5, 1.0, 1.0};
  tc.initial.signal_sd = 1.0;
  tc.initial.noise_sd = 0.01;
  GpModel model;
  model.features.kind = EstimatorKind::kGp2;
  for (std::size_t j = 0; j < kJaws; ++j) model.jaws[j] = trainJaw(x, y, 2, tc);
  GpJawPredictor mean;
  std::string err;
  ASSERT_TRUE(mean.load(model.jaws[0], GpVarianceMode::kExact, err)) << err;
  CycleInput in;
  in.position_rad.fill(0.2);
  in.torque_nm.fill(0.0);
  const double at_peak = mean.predictMean({0.2, 0.0, 0.0, 0.0});
  ASSERT_NEAR(at_peak, 2.0, 0.05);
  double previous_bias = 0.0;
  for (double sd : {0.002, 0.005, 0.01, 0.02}) {
    GpUkfConfig cfg;
    cfg.input_sd[1] = sd;
    GpUkf f;
    ASSERT_TRUE(f.load(model, GpVarianceMode::kExact, cfg, err)) << err;
    CycleOutput out;
    f.step(in, out);
    const double bias = f.lastMeasurement(0) - at_peak;
    // The exact average of a Gaussian bump A exp(−τ²/2w²) over τ ~ N(0, σ²) is A w/√(w² + σ²); the sigma
    // points and the GP's fit of the bump each add a little error.
    const double exact = 2.0 * (0.03 / std::sqrt(0.03 * 0.03 + sd * sd) - 1.0);
    EXPECT_LT(bias, previous_bias) << sd;
    EXPECT_NEAR(bias, exact, 0.15 * std::abs(exact) + 0.01) << sd;
    EXPECT_GT(f.lastMeasurementVariance(0), 0.0);
    previous_bias = bias;
  }
}

// How GP2UKF compares with GP2 on one jaw of a recording. "Peaks": true force above 80 % of its maximum.
struct Comparison {
  double rough_gp2_n = 0.0, rough_ukf_n = 0.0;  ///< RMS step-to-step change [N]
  double all_gp2_n = 0.0, all_ukf_n = 0.0;      ///< mean |estimate − truth| [N]
  double peak_gp2_n = 0.0, peak_ukf_n = 0.0;    ///< … at the peaks [N]
  double off_gp2_n = 0.0, off_ukf_n = 0.0;      ///< … elsewhere [N]
  double below_n = 0.0;                         ///< mean (GP2UKF − GP2) at the peaks [N]
  std::size_t delay_ms = 0;  ///< lag (0-100 ms) best aligning GP2UKF with GP2 away from the peaks
  std::size_t peak_samples = 0;
};

Comparison compare(const std::vector<std::array<double, kJaws>>& a,
                   const std::vector<std::array<double, kJaws>>& b,
                   const std::vector<std::array<double, kJaws>>& truth, std::size_t j) {
  const std::size_t n = truth.size();
  double max_truth = 0.0;
  for (const auto& t : truth) max_truth = std::max(max_truth, t[j]);
  std::vector<bool> peak(n);
  for (std::size_t k = 0; k < n; ++k) peak[k] = truth[k][j] > 0.8 * max_truth;
  Comparison c;
  for (std::size_t k = 0; k < n; ++k) {
    const double ea = std::abs(a[k][j] - truth[k][j]);
    const double eb = std::abs(b[k][j] - truth[k][j]);
    c.all_gp2_n += ea;
    c.all_ukf_n += eb;
    if (peak[k]) {
      c.peak_gp2_n += ea;
      c.peak_ukf_n += eb;
      c.below_n += b[k][j] - a[k][j];
      ++c.peak_samples;
    } else {
      c.off_gp2_n += ea;
      c.off_ukf_n += eb;
    }
    if (k > 0) {
      c.rough_gp2_n += (a[k][j] - a[k - 1][j]) * (a[k][j] - a[k - 1][j]);
      c.rough_ukf_n += (b[k][j] - b[k - 1][j]) * (b[k][j] - b[k - 1][j]);
    }
  }
  const double np = static_cast<double>(std::max<std::size_t>(c.peak_samples, 1));
  const double no = static_cast<double>(std::max<std::size_t>(n - c.peak_samples, 1));
  c.rough_gp2_n = std::sqrt(c.rough_gp2_n / static_cast<double>(n - 1));
  c.rough_ukf_n = std::sqrt(c.rough_ukf_n / static_cast<double>(n - 1));
  c.all_gp2_n /= static_cast<double>(n);
  c.all_ukf_n /= static_cast<double>(n);
  c.peak_gp2_n /= np;
  c.peak_ukf_n /= np;
  c.below_n /= np;
  c.off_gp2_n /= no;
  c.off_ukf_n /= no;
  // Against GP2 rather than the truth: the error against the truth is dominated by GP2's own bias.
  double best = 1e300;
  for (std::size_t lag = 0; lag <= 100; ++lag) {
    double s = 0.0;
    std::size_t m = 0;
    for (std::size_t k = 0; k + lag < n; ++k) {
      if (peak[k]) continue;
      s += std::abs(b[k + lag][j] - a[k][j]);
      ++m;
    }
    s /= static_cast<double>(m);
    if (s < best) {
      best = s;
      c.delay_ms = lag;
    }
  }
  return c;
}

// GP2 over the test recording: the reference of every comparison, run once.
const std::vector<std::array<double, kJaws>>& gp2Outputs() {
  static const auto out = [] {
    GpEstimator gp2;
    std::string err;
    EXPECT_TRUE(gp2.load(fixture().model, GpVarianceMode::kExact, err)) << err;
    return run(gp2, fixture().test);
  }();
  return out;
}

std::array<Comparison, kJaws> compareWithGp2(const GpUkfConfig& config) {
  const Fixture& fx = fixture();
  std::string err;
  GpUkf gp2ukf;
  EXPECT_TRUE(gp2ukf.load(fx.model, GpVarianceMode::kExact, config, err)) << err;
  EXPECT_EQ(gp2ukf.kind(), EstimatorKind::kGp2Ukf);
  const auto& a = gp2Outputs();
  const auto b = run(gp2ukf, fx.test);
  return {compare(a, b, fx.test.truth_n, 0), compare(a, b, fx.test.truth_n, 1)};
}

// The seed's qualitative finding (RA-L 2017 §IV, Figs. 6-7, Table II): GP2UKF is smoother than GP2, it is
// "conservative" with its largest errors at the force peaks, there is no clear delay elsewhere, and its mean
// error is a little worse (0.07 → 0.11 N there). Each part is asserted on simulated data with the default
// GpUkfConfig (docs/estimators.md has the numbers).
TEST(GpUkf, smootherThanGp2ConservativeAtPeaksWithoutDelay) {
  const auto cmp = compareWithGp2({});
  for (std::size_t j = 0; j < kJaws; ++j) {
    const Comparison& c = cmp[j];
    ASSERT_GT(c.peak_samples, 100u);
    std::printf(
        "jaw %zu: roughness GP2 %.4f, GP2UKF %.4f N/step; mean |e| GP2 %.3f, GP2UKF %.3f N; at the peaks "
        "%.3f, %.3f N (GP2UKF − GP2 there %+.3f N); elsewhere %.3f, %.3f N; delay %zu ms\n",
        j, c.rough_gp2_n, c.rough_ukf_n, c.all_gp2_n, c.all_ukf_n, c.peak_gp2_n, c.peak_ukf_n, c.below_n,
        c.off_gp2_n, c.off_ukf_n, c.delay_ms);
    EXPECT_LT(c.rough_ukf_n, 0.2 * c.rough_gp2_n) << "jaw " << j << ": GP2UKF not clearly smoother";
    EXPECT_LT(c.below_n, -0.03) << "jaw " << j << ": GP2UKF not conservative at the peaks";
    const double peak_growth = c.peak_ukf_n - c.peak_gp2_n;
    EXPECT_GT(peak_growth, 0.03) << "jaw " << j << ": no larger error at the peaks";
    EXPECT_GT(peak_growth, 2.0 * (c.off_ukf_n - c.off_gp2_n)) << "jaw " << j << ": error not at the peaks";
    EXPECT_LE(c.delay_ms, 5u) << "jaw " << j << ": visible delay";
    EXPECT_LT(c.all_ukf_n, c.all_gp2_n + 0.06) << "jaw " << j << ": smoothing cost too much accuracy";
  }
}

// The finding comes from the torque band σ_Γ: with the sensing noise alone the peaks barely move, and the
// peak error grows with σ_Γ. Prints the table of docs/estimators.md.
TEST(GpUkf, peakErrorGrowsWithTheTorqueBand) {
  std::array<double, kJaws> previous{-1.0, -1.0};
  for (double sd_nm : {1.5e-3, 5e-3, 1e-2, 1.5e-2}) {
    GpUkfConfig cfg;
    cfg.input_sd[1] = sd_nm;
    const auto cmp = compareWithGp2(cfg);
    for (std::size_t j = 0; j < kJaws; ++j) {
      const Comparison& c = cmp[j];
      const double growth = c.peak_ukf_n - c.peak_gp2_n;
      std::printf(
          "sigma_torque %.4f N·m jaw %zu: peak |e| growth %+.3f N, elsewhere %+.3f N, roughness %.4f N, "
          "delay %zu ms\n",
          sd_nm, j, growth, c.off_ukf_n - c.off_gp2_n, c.rough_ukf_n, c.delay_ms);
      EXPECT_GT(growth, previous[j]) << sd_nm << " jaw " << j;
      if (sd_nm < 2e-3) {
        EXPECT_LT(std::abs(growth), 0.02) << "jaw " << j;
      }
      previous[j] = growth;
    }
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
  // Worse than GP3, as in the seed (Table II: 0.10 → 0.12 N), but not by more than the smoothing explains.
  EXPECT_LT(eb, ea + 0.1);
}

TEST(GpUkf, stepAndSkipDoNotAllocateAndSkipGrowsTheForceVariance) {
  const Fixture& fx = fixture();
  std::string err;
  GpUkf f;
  ASSERT_TRUE(f.load(fx.model, GpVarianceMode::kExact, {}, err)) << err;
  CycleOutput out;
  f.step(fx.test.inputs[0], out);
  test::AllocationScope scope;
  for (std::size_t k = 1; k < 500; ++k) f.step(fx.test.inputs[k], out);
  const double p_before = f.forceVarianceN2(0);
  EXPECT_EQ(f.skip(1e-3), (JawFlags{0, 0}));
  EXPECT_EQ(scope.count(), 0u);
  // P grows by q² dt (Algorithm 1's P_q = P + Q).
  const double q = GpUkfConfig{}.force_rw_n_per_sqrt_s;
  EXPECT_NEAR(f.forceVarianceN2(0), p_before + q * q * 1e-3, 1e-15);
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
