// SPDX-License-Identifier: MIT
// GP2/GP3: kernel, training math, run-time predictor and estimator, against hand-computed references and
// scikit-learn golden vectors (tests/tools/make_gp_golden.py → tests/data/gp_golden_*.txt).
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "estimators/gp_estimator.hpp"
#include "estimators/gp_features.hpp"
#include "estimators/gp_predictor.hpp"
#include "estimators/gp_train.hpp"
#include "support/alloc_counter.hpp"

namespace est = gripforce::est;
using est::GpHyper;
using est::GpJawModel;
using est::GpJawPredictor;
using est::GpPrediction;
using est::GpTrainConfig;
using est::GpVarianceMode;
using est::GpVector;

namespace {

using Golden = std::map<std::string, std::vector<double>>;

Golden loadGolden(const std::string& name) {
  std::ifstream in(std::string(GRIPFORCE_TEST_DATA_DIR) + "/" + name);
  EXPECT_TRUE(in.good()) << name;
  Golden g;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream s(line);
    std::string key;
    s >> key;
    double v;
    while (s >> v) g[key].push_back(v);
  }
  return g;
}

/// The paper's fixed hyperparameters, σ uncalibrated (κ = 1, no sensor noise: σ is that of a measured force,
/// as scikit-learn's predict(return_std=True) with a WhiteKernel gives it).
GpTrainConfig fixedConfig(const GpHyper& h) {
  GpTrainConfig c;
  c.optimize = false;
  c.initial = h;
  c.calibrate_sigma = false;
  return c;
}

GpHyper goldenHyper(const Golden& g) {
  GpHyper h;
  const auto d = static_cast<std::size_t>(g.at("dims")[0]);
  for (std::size_t k = 0; k < d; ++k) h.length_scale[k] = g.at("length")[k];
  h.signal_sd = g.at("signal_sd")[0];
  h.noise_sd = g.at("noise_sd")[0];
  return h;
}

GpVector row(const std::vector<double>& x, std::size_t i, std::size_t d) {
  GpVector v{};
  for (std::size_t k = 0; k < d; ++k) v[k] = x[i * d + k];
  return v;
}

/// A smooth 2-D jaw-like data set for predictor tests.
void synthetic(std::size_t n, std::uint64_t seed, std::vector<double>& x, std::vector<double>& y) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> q(-0.4, 0.6), tau(-0.05, 0.05);
  std::normal_distribution<double> noise(0.0, 0.05);
  x.clear();
  y.clear();
  for (std::size_t i = 0; i < n; ++i) {
    const double qi = q(rng), ti = tau(rng);
    x.push_back(qi);
    x.push_back(ti);
    y.push_back(20.0 * std::max(0.0, qi - 0.1) + 30.0 * ti + noise(rng));
  }
}

double relErr(double a, double b) { return std::fabs(a - b) / std::max(std::fabs(b), 1e-300); }

}  // namespace

// ---- hand-computed references
// ------------------------------------------------------------------------------

TEST(GpPredictor, singlePointMatchesClosedForm) {
  // N = 1, D = 1: mean = μ_y + s_y·k y_s/(σ_f²+σ_n²), var_f = σ_f² − k²/(σ_f²+σ_n²). With one point the
  // standardisation has s = 1 (constant) and y_s = 0, so use a hand-built model instead of trainJaw.
  GpJawModel m;
  m.dims = 1;
  m.hyper.length_scale = {0.5, 0, 0, 0};
  m.hyper.signal_sd = 2.0;
  m.hyper.noise_sd = 0.5;
  m.norm.input_mean = {0, 0, 0, 0};
  m.norm.input_scale = {1, 0, 0, 0};
  m.norm.output_mean_n = 1.0;
  m.norm.output_scale_n = 3.0;
  m.range_min = {0.3, 0, 0, 0};
  m.range_max = {0.3, 0, 0, 0};
  m.ood_latent_sd_n = 100.0;
  m.inputs = {0.3};
  m.targets = {4.0};
  const double kxx = 4.0 + 0.25;
  m.chol = {std::sqrt(kxx)};
  m.alpha = {1.0 / kxx};  // y_s = (4 − 1)/3 = 1
  GpJawPredictor p;
  std::string err;
  ASSERT_TRUE(p.load(m, GpVarianceMode::kExact, err)) << err;
  GpPrediction out;
  p.predict({0.55, 0, 0, 0}, out);
  const double k = 4.0 * std::exp(-0.5 * (0.25 * 0.25) / 0.25);
  EXPECT_NEAR(out.mean_n, 1.0 + 3.0 * k / kxx, 1e-14);
  const double var_f = 4.0 - k * k / kxx;
  EXPECT_NEAR(out.latent_sd_n, 3.0 * std::sqrt(var_f), 1e-13);
  EXPECT_NEAR(out.sigma_n, 3.0 * std::sqrt(var_f + 0.25), 1e-13);
}

TEST(GpTrain, twoPointsMatchClosedFormInverse) {
  // N = 2, D = 1 with the 2×2 inverse written out: K = [a b; b a], K⁻¹ = [a −b; −b a]/(a² − b²).
  const std::vector<double> x = {-1.0, 1.0};
  const std::vector<double> y = {1.0,
                                 3.0};  // standardised: μ = 0/2, s_x = 1; μ_y = 2, s_y = 1; y_s = (−1, 1)
  GpHyper h;
  h.length_scale = {1.5, 0, 0, 0};
  h.signal_sd = 0.8;
  h.noise_sd = 0.3;
  const GpJawModel m = est::trainJaw(x, y, 1, fixedConfig(h));
  const double a = 0.64 + 0.09, b = 0.64 * std::exp(-0.5 * 4.0 / 2.25);
  const double det = a * a - b * b;
  // α = K⁻¹ y_s
  EXPECT_NEAR(m.alpha[0], (a * -1.0 - b * 1.0) / det, 1e-14);
  EXPECT_NEAR(m.alpha[1], (-b * -1.0 + a * 1.0) / det, 1e-14);
  // LML = −½ yᵀK⁻¹y − ½ log det K − log 2π
  const double quad = (a * 1.0 + a * 1.0 + 2.0 * b) / det;  // y = (−1, 1): a + a − 2b(−1·1)
  EXPECT_NEAR(m.log_marginal_likelihood, -0.5 * quad - 0.5 * std::log(det) - std::log(2.0 * M_PI), 1e-13);
  // Prediction at x* = 0 (standardised 0): k* = (c, c), mean = c·(α0+α1), var_f = σ_f² − k*ᵀK⁻¹k*.
  GpJawPredictor p;
  std::string err;
  ASSERT_TRUE(p.load(m, GpVarianceMode::kExact, err)) << err;
  GpPrediction out;
  p.predict({0.0, 0, 0, 0}, out);
  const double c = 0.64 * std::exp(-0.5 * 1.0 / 2.25);
  EXPECT_NEAR(out.mean_n, 2.0 + c * (m.alpha[0] + m.alpha[1]), 1e-14);
  const double kik = c * c * (2.0 * a - 2.0 * b) / det;
  EXPECT_NEAR(out.latent_sd_n, std::sqrt(0.64 - kik), 1e-13);
  EXPECT_NEAR(out.sigma_n, std::sqrt(0.64 - kik + 0.09), 1e-13);
}

TEST(GpTrain, gradientMatchesFiniteDifferences) {
  std::vector<double> x, y;
  synthetic(40, 3, x, y);
  const auto norm = est::computeStandardisation(x, y, 2);
  Eigen::MatrixXd xs;
  Eigen::VectorXd ys;
  est::standardise(x, y, 2, norm, xs, ys);
  GpHyper h;
  h.length_scale = {0.6, 1.7, 0, 0};
  h.signal_sd = 1.1;
  h.noise_sd = 0.2;
  Eigen::VectorXd g;
  (void)est::logMarginalLikelihood(xs, ys, h, &g);
  const Eigen::VectorXd t = est::toLogParams(h, 2);
  for (Eigen::Index j = 0; j < t.size(); ++j) {
    const double step = 1e-5;
    Eigen::VectorXd tp = t, tm = t;
    tp(j) += step;
    tm(j) -= step;
    const double fd = (est::logMarginalLikelihood(xs, ys, est::fromLogParams(tp)) -
                       est::logMarginalLikelihood(xs, ys, est::fromLogParams(tm))) /
                      (2 * step);
    EXPECT_NEAR(g(j), fd, 1e-5 * std::max(1.0, std::fabs(fd))) << "θ_" << j;
  }
}

/// The LML and its gradient the textbook way (GPML Alg. 2.1, Eq. 5.9), dense and unoptimised: std::exp per
/// pair of the full K, K⁻¹ by solving against the identity, each ∂K/∂θ_j formed as a dense matrix and
/// ½ tr((ααᵀ − K⁻¹) ∂K/∂θ_j) summed over all N² entries.
double referenceLml(const Eigen::MatrixXd& xs, const Eigen::VectorXd& ys, const GpHyper& h,
                    Eigen::VectorXd& grad) {
  const Eigen::Index n = xs.rows(), d = xs.cols();
  const double sf2 = h.signal_sd * h.signal_sd, sn2 = h.noise_sd * h.noise_sd;
  Eigen::MatrixXd e(n, n);
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index k = 0; k < n; ++k) {
      double r2 = 0.0;
      for (Eigen::Index c = 0; c < d; ++c) {
        const double l = h.length_scale[static_cast<std::size_t>(c)];
        r2 += (xs(i, c) - xs(k, c)) * (xs(i, c) - xs(k, c)) / (l * l);
      }
      e(i, k) = std::exp(-0.5 * r2);
    }
  const Eigen::MatrixXd kmat = sf2 * e + sn2 * Eigen::MatrixXd::Identity(n, n);
  const Eigen::LLT<Eigen::MatrixXd> llt(kmat);
  const Eigen::VectorXd alpha = llt.solve(ys);
  const Eigen::MatrixXd kinv = llt.solve(Eigen::MatrixXd::Identity(n, n));
  const Eigen::MatrixXd w = alpha * alpha.transpose() - kinv;
  grad.resize(d + 2);
  for (Eigen::Index c = 0; c < d; ++c) {
    const double l = h.length_scale[static_cast<std::size_t>(c)];
    Eigen::MatrixXd dk(n, n);
    for (Eigen::Index i = 0; i < n; ++i)
      for (Eigen::Index k = 0; k < n; ++k)
        dk(i, k) = sf2 * e(i, k) * (xs(i, c) - xs(k, c)) * (xs(i, c) - xs(k, c)) / (l * l);
    grad(c) = 0.5 * (w.cwiseProduct(dk)).sum();
  }
  grad(d) = 0.5 * (w.cwiseProduct(2.0 * sf2 * e)).sum();
  grad(d + 1) = 0.5 * (w.cwiseProduct(2.0 * sn2 * Eigen::MatrixXd::Identity(n, n))).sum();
  // −½ log det K = −Σ log L_ii
  return -0.5 * ys.dot(alpha) - llt.matrixLLT().diagonal().array().log().sum() -
         0.5 * static_cast<double>(n) * std::log(2.0 * M_PI);
}

// The blocked, lower-triangle, vector-exp evaluation against the dense textbook one, for sizes that are and
// are not multiples of its 64-row blocks, D = 1..3. Both are rounding-limited: with K's condition number
// below 1e3 here, the LML agrees to 1e-10 relative and every gradient entry to 1e-8 of its scale.
TEST(GpTrain, lmlAndGradientEqualTheDenseTextbookFormula) {
  for (std::size_t dims = 1; dims <= 3; ++dims) {
    for (std::size_t n : {7U, 64U, 150U, 300U}) {
      std::mt19937_64 rng(100 * dims + n);
      std::uniform_real_distribution<double> u(-1.0, 1.0);
      std::vector<double> x(n * dims), y(n);
      for (std::size_t i = 0; i < n; ++i) {
        double s = 0.0;
        for (std::size_t k = 0; k < dims; ++k) s += std::sin(2.0 * (x[i * dims + k] = u(rng)));
        y[i] = s + 0.1 * u(rng);
      }
      const auto norm = est::computeStandardisation(x, y, dims);
      Eigen::MatrixXd xs;
      Eigen::VectorXd ys;
      est::standardise(x, y, dims, norm, xs, ys);
      GpHyper h;
      h.length_scale = {0.7, 1.3, 0.9, 0.0};
      for (std::size_t k = dims; k < est::kGpMaxDims; ++k) h.length_scale[k] = 0.0;
      h.signal_sd = 1.1;
      h.noise_sd = 0.3;
      Eigen::VectorXd g, g_ref;
      const double lml = est::logMarginalLikelihood(xs, ys, h, &g);
      const double lml_ref = referenceLml(xs, ys, h, g_ref);
      EXPECT_NEAR(lml, lml_ref, 1e-10 * std::fabs(lml_ref)) << "D " << dims << " N " << n;
      EXPECT_EQ(est::logMarginalLikelihood(xs, ys, h), lml) << "the value does not depend on the gradient";
      ASSERT_EQ(g.size(), g_ref.size());
      const double scale = std::max(1.0, g_ref.cwiseAbs().maxCoeff());
      for (Eigen::Index j = 0; j < g.size(); ++j)
        EXPECT_NEAR(g(j), g_ref(j), 1e-8 * scale) << "D " << dims << " N " << n << " θ_" << j;
    }
  }
}

// Starts run on threads; each start's point is fixed by its index, so 1, 2 or 5 threads give the same
// hyperparameters and LML, bit for bit.
TEST(GpTrain, optimisedHyperparametersDoNotDependOnTheThreadCount) {
  std::vector<double> x, y;
  synthetic(120, 11, x, y);
  const auto norm = est::computeStandardisation(x, y, 2);
  Eigen::MatrixXd xs;
  Eigen::VectorXd ys;
  est::standardise(x, y, 2, norm, xs, ys);
  GpTrainConfig c;
  c.initial = est::paperHyper(2);
  c.restarts = 4;
  c.max_evaluations = 60;
  std::vector<GpHyper> found;
  std::vector<double> lmls;
  for (int threads : {1, 2, 5}) {
    c.threads = threads;
    double lml = 0.0;
    int calls = 0;
    found.push_back(est::optimiseHyper(xs, ys, c, lml, [&](const est::GpTrainProgress&) { ++calls; }));
    lmls.push_back(lml);
    EXPECT_GT(calls, 0);
  }
  for (std::size_t i = 1; i < found.size(); ++i) {
    EXPECT_EQ(lmls[i], lmls[0]);
    EXPECT_EQ(found[i].signal_sd, found[0].signal_sd);
    EXPECT_EQ(found[i].noise_sd, found[0].noise_sd);
    for (std::size_t k = 0; k < 2; ++k) EXPECT_EQ(found[i].length_scale[k], found[0].length_scale[k]);
  }
  // The best of the starts is at least as good as the first start alone.
  c.restarts = 0;
  double first = 0.0;
  (void)est::optimiseHyper(xs, ys, c, first);
  EXPECT_GE(lmls[0], first);
}

// ---- scikit-learn golden vectors
// -----------------------------------------------------------------------------

class GpGolden : public ::testing::TestWithParam<const char*> {};

TEST_P(GpGolden, meanAndSigmaMatchSklearnTo1e9Relative) {
  const Golden g = loadGolden(GetParam());
  const auto d = static_cast<std::size_t>(g.at("dims")[0]);
  const GpJawModel m = est::trainJaw(g.at("x"), g.at("y"), d, fixedConfig(goldenHyper(g)));
  for (GpVarianceMode mode : {GpVarianceMode::kExact}) {
    GpJawPredictor p;
    std::string err;
    ASSERT_TRUE(p.load(m, mode, err)) << err;
    const auto& tx = g.at("test_x");
    for (std::size_t i = 0; i < tx.size() / d; ++i) {
      GpPrediction out;
      p.predict(row(tx, i, d), out);
      EXPECT_LE(relErr(out.mean_n, g.at("mean")[i]), 1e-9) << i << ": " << out.mean_n;
      EXPECT_LE(relErr(out.sigma_n, g.at("std")[i]), 1e-9) << i << ": " << out.sigma_n;
    }
  }
}

TEST_P(GpGolden, logMarginalLikelihoodAndGradientMatchSklearnTo1e8) {
  const Golden g = loadGolden(GetParam());
  const auto d = static_cast<std::size_t>(g.at("dims")[0]);
  const auto norm = est::computeStandardisation(g.at("x"), g.at("y"), d);
  Eigen::MatrixXd xs;
  Eigen::VectorXd ys;
  est::standardise(g.at("x"), g.at("y"), d, norm, xs, ys);
  Eigen::VectorXd grad;
  const double lml = est::logMarginalLikelihood(xs, ys, goldenHyper(g), &grad);
  EXPECT_LE(relErr(lml, g.at("lml")[0]), 1e-8) << lml;
  // sklearn θ = (log σ_f², log ℓ.., log σ_n²); ours = (log ℓ.., log σ_f, log σ_n): ∂/∂log σ² = ½ ∂/∂log σ.
  const auto& gs = g.at("grad_sklearn");
  const double scale = std::max(1.0, std::fabs(lml));
  EXPECT_NEAR(0.5 * grad(static_cast<Eigen::Index>(d)), gs[0], 1e-8 * scale);
  for (std::size_t k = 0; k < d; ++k)
    EXPECT_NEAR(grad(static_cast<Eigen::Index>(k)), gs[1 + k], 1e-8 * scale);
  EXPECT_NEAR(0.5 * grad(static_cast<Eigen::Index>(d + 1)), gs[d + 1], 1e-8 * scale);
}

TEST_P(GpGolden, optimisedLikelihoodNotBelowSklearn) {
  const Golden g = loadGolden(GetParam());
  const auto d = static_cast<std::size_t>(g.at("dims")[0]);
  GpTrainConfig c;
  c.optimize = true;
  c.initial = goldenHyper(g);
  c.restarts = 5;
  const GpJawModel m = est::trainJaw(g.at("x"), g.at("y"), d, c);
  const double sk = g.at("opt_lml")[0];
  EXPECT_GE(m.log_marginal_likelihood, sk - 1e-6 * std::fabs(sk))
      << "ours " << m.log_marginal_likelihood << " sklearn " << sk;
}

INSTANTIATE_TEST_SUITE_P(Sklearn, GpGolden,
                         ::testing::Values("gp_golden_gp2.txt", "gp_golden_gp3.txt", "gp_golden_paper.txt"));

// ---- run-time predictor
// ------------------------------------------------------------------------------------

TEST(GpPredictor, predictDoesNotAllocateInEitherMode) {
  std::vector<double> x, y;
  synthetic(300, 11, x, y);
  const GpJawModel m = est::trainJaw(x, y, 2, fixedConfig(est::paperHyper(2)));
  for (GpVarianceMode mode : {GpVarianceMode::kExact, GpVarianceMode::kFloat32, GpVarianceMode::kGrid}) {
    GpJawPredictor p;
    std::string err;
    ASSERT_TRUE(p.load(m, mode, err)) << err;
    GpPrediction out;
    gripforce::test::AllocationScope scope;
    for (int i = 0; i < 100; ++i) p.predict({0.01 * i - 0.4, 0.001 * i - 0.05, 0, 0}, out);
    EXPECT_EQ(scope.count(), 0u);
  }
}

TEST(GpPredictor, meanOnlyEqualsPredictsMeanBitForBitWithoutAllocating) {
  std::vector<double> x, y;
  synthetic(300, 13, x, y);
  const GpJawModel m = est::trainJaw(x, y, 2, fixedConfig(est::paperHyper(2)));
  for (GpVarianceMode mode : {GpVarianceMode::kExact, GpVarianceMode::kFloat32, GpVarianceMode::kGrid}) {
    GpJawPredictor p;
    std::string err;
    ASSERT_TRUE(p.load(m, mode, err)) << err;
    std::vector<double> means(200);
    {
      gripforce::test::AllocationScope scope;
      for (std::size_t i = 0; i < means.size(); ++i)
        means[i] = p.predictMean({0.006 * i - 0.5, 0.0006 * i - 0.06, 0, 0});
      EXPECT_EQ(scope.count(), 0u);
    }
    GpPrediction out;
    for (std::size_t i = 0; i < means.size(); ++i) {
      p.predict({0.006 * i - 0.5, 0.0006 * i - 0.06, 0, 0}, out);
      ASSERT_EQ(means[i], out.mean_n) << i;  // also outside the training range (no range check)
    }
  }
}

TEST(GpPredictor, float32FactorStaysWithinItsStatedBound) {
  std::vector<double> x, y;
  synthetic(500, 12, x, y);
  GpHyper h;
  h.length_scale = {0.3, 0.5, 0, 0};
  h.signal_sd = 1.0;
  h.noise_sd = 0.05;
  const GpJawModel m = est::trainJaw(x, y, 2, fixedConfig(h));
  GpJawPredictor exact, f32;
  std::string err;
  ASSERT_TRUE(exact.load(m, GpVarianceMode::kExact, err)) << err;
  ASSERT_TRUE(f32.load(m, GpVarianceMode::kFloat32, err)) << err;
  const double bound = f32.latentVarianceBound();
  EXPECT_GT(bound, 0.0);
  // The bound must be useful: well below the prior variance (σ_f s_y)².
  const double prior = std::pow(h.signal_sd * m.norm.output_scale_n, 2);
  EXPECT_LT(bound, 1e-2 * prior);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> q(-0.6, 0.8), t(-0.07, 0.07);
  double worst = 0.0;
  for (int i = 0; i < 2000; ++i) {
    const GpVector xi{q(rng), t(rng), 0, 0};
    GpPrediction a, b;
    exact.predict(xi, a);
    f32.predict(xi, b);
    EXPECT_EQ(a.mean_n, b.mean_n);  // the mean path is float64 in both modes
    const double dv = std::fabs(a.latent_sd_n * a.latent_sd_n - b.latent_sd_n * b.latent_sd_n);
    worst = std::max(worst, dv);
    ASSERT_LE(dv, bound + 1e-12 * prior) << i;
  }
  RecordProperty("worst_var_err_n2", std::to_string(worst));
  RecordProperty("bound_n2", std::to_string(bound));
}

/// A smooth 3-D (GP3-like) data set: q, τ, q̇.
void synthetic3(std::size_t n, std::uint64_t seed, std::vector<double>& x, std::vector<double>& y) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> q(-0.4, 0.6), tau(-0.05, 0.05), qd(-2.0, 2.0);
  std::normal_distribution<double> noise(0.0, 0.05);
  x.clear();
  y.clear();
  for (std::size_t i = 0; i < n; ++i) {
    const double qi = q(rng), ti = tau(rng), vi = qd(rng);
    x.insert(x.end(), {qi, ti, vi});
    y.push_back(20.0 * std::max(0.0, qi - 0.1) + 30.0 * ti + 0.3 * vi + noise(rng));
  }
}

TEST(GpPredictor, gridSigmaStaysWithinOnePercentOfNoiseSigmaInsideTheBox) {
  struct Case {
    std::size_t d;
    std::size_t n;
    GpHyper h;
  };
  GpHyper short2;
  short2.length_scale = {0.3, 0.5, 0, 0};
  short2.signal_sd = 0.9;
  short2.noise_sd = 0.1;  // small noise: the tightest bound
  GpHyper h3;
  h3.length_scale = {0.6, 0.8, 1.0, 0};
  h3.signal_sd = 0.5;
  h3.noise_sd = 0.2;
  for (const Case& c : {Case{2, 400, est::paperHyper(2)}, Case{2, 500, short2}, Case{3, 400, h3}}) {
    std::vector<double> x, y;
    if (c.d == 2)
      synthetic(c.n, 31, x, y);
    else
      synthetic3(c.n, 32, x, y);
    const GpJawModel m = est::trainJaw(x, y, c.d, fixedConfig(c.h));
    GpJawPredictor exact, grid;
    std::string err;
    ASSERT_TRUE(exact.load(m, GpVarianceMode::kExact, err)) << err;
    ASSERT_TRUE(grid.load(m, GpVarianceMode::kGrid, err)) << err;
    EXPECT_GT(grid.gridNodes(), 0u);
    const double tol_n = est::kGridSigmaTolerance * c.h.noise_sd * m.norm.output_scale_n;
    EXPECT_LE(grid.gridCheckedErrorN(), 0.5 * tol_n);
    // Random points in the box (range plus margin), drawn independently of the loader's check set.
    std::mt19937_64 rng(77 + c.d);
    std::uniform_real_distribution<double> u01(0.0, 1.0);
    double worst = 0.0;
    for (int i = 0; i < 5000; ++i) {
      GpVector xi{};
      for (std::size_t k = 0; k < c.d; ++k) {
        const double w = m.range_max[k] - m.range_min[k];
        const double lo = m.range_min[k] - m.range_margin * w;
        xi[k] = lo + (w * (1.0 + 2.0 * m.range_margin)) * u01(rng);
      }
      GpPrediction a, b;
      exact.predict(xi, a);
      grid.predict(xi, b);
      ASSERT_FALSE(b.out_of_range) << i;
      EXPECT_EQ(a.mean_n, b.mean_n);  // the mean is computed, never tabulated
      const double e = std::fabs(a.sigma_n - b.sigma_n);
      worst = std::max(worst, e);
      ASSERT_LE(e, tol_n) << "D=" << c.d << " point " << i;
    }
    RecordProperty("worst_sigma_err_over_tol_d" + std::to_string(c.d), std::to_string(worst / tol_n));
  }
}

TEST(GpPredictor, gridSendsThePriorSigmaAndOodOutsideTheBox) {
  std::vector<double> x, y;
  synthetic(300, 33, x, y);
  const GpJawModel m = est::trainJaw(x, y, 2, fixedConfig(est::paperHyper(2)));
  GpJawPredictor grid;
  std::string err;
  ASSERT_TRUE(grid.load(m, GpVarianceMode::kGrid, err)) << err;
  const GpHyper& h = m.hyper;
  const double sy = m.norm.output_scale_n;
  const double w = m.range_max[0] - m.range_min[0];
  for (const GpVector& xi : {GpVector{m.range_max[0] + 0.2 * w, 0.0, 0, 0}, GpVector{0.1, 1.0, 0, 0},
                             GpVector{std::nan(""), 0.0, 0, 0}}) {
    GpPrediction out;
    grid.predict(xi, out);
    EXPECT_TRUE(out.out_of_range);
    EXPECT_TRUE(out.out_of_distribution);
    EXPECT_DOUBLE_EQ(out.latent_sd_n, sy * h.signal_sd);
    EXPECT_DOUBLE_EQ(out.sigma_n, sy * std::sqrt(h.signal_sd * h.signal_sd + h.noise_sd * h.noise_sd));
  }
}

TEST(GpPredictor, gridRefusesFourInputsWithAClearError) {
  std::vector<double> x3, y;
  synthetic3(100, 34, x3, y);
  std::vector<double> x;
  for (std::size_t i = 0; i < y.size(); ++i) {
    x.insert(x.end(), {x3[3 * i], x3[3 * i + 1], x3[3 * i + 2], 0.01 * static_cast<double>(i % 7)});
  }
  const GpJawModel m = est::trainJaw(x, y, 4, fixedConfig(est::paperHyper(4)));
  GpJawPredictor grid;
  std::string err;
  EXPECT_FALSE(grid.load(m, GpVarianceMode::kGrid, err));
  EXPECT_NE(err.find("4 (wrist input)"), std::string::npos) << err;
  EXPECT_FALSE(grid.loaded());
}

TEST(GpPredictor, varianceModeNamesRoundTrip) {
  for (GpVarianceMode m : {GpVarianceMode::kExact, GpVarianceMode::kFloat32, GpVarianceMode::kGrid}) {
    GpVarianceMode back = GpVarianceMode::kExact;
    EXPECT_TRUE(est::parseVarianceMode(est::toString(m), back));
    EXPECT_EQ(back, m);
  }
  GpVarianceMode untouched = GpVarianceMode::kFloat32;
  EXPECT_FALSE(est::parseVarianceMode("Grid", untouched));
  EXPECT_EQ(untouched, GpVarianceMode::kFloat32);
}

TEST(GpPredictor, flagsInputsOutsideTrainingRangeOrWithLargeLatentSigma) {
  std::vector<double> x, y;
  synthetic(200, 13, x, y);
  GpTrainConfig c = fixedConfig(est::paperHyper(2));
  c.range_margin = 0.1;
  const GpJawModel m = est::trainJaw(x, y, 2, c);
  GpJawPredictor p;
  std::string err;
  ASSERT_TRUE(p.load(m, GpVarianceMode::kExact, err)) << err;
  GpPrediction out;
  p.predict({0.1, 0.0, 0, 0}, out);
  EXPECT_FALSE(out.out_of_distribution);
  const double w = m.range_max[0] - m.range_min[0];
  p.predict({m.range_max[0] + 0.05 * w, 0.0, 0, 0}, out);  // inside the margin
  EXPECT_FALSE(out.out_of_range);
  p.predict({m.range_max[0] + 0.2 * w, 0.0, 0, 0}, out);
  EXPECT_TRUE(out.out_of_range);
  EXPECT_TRUE(out.out_of_distribution);
  p.predict({std::nan(""), 0.0, 0, 0}, out);
  EXPECT_TRUE(out.out_of_distribution);
  // Latent σ threshold: a model with a tiny threshold flags even in-range inputs.
  GpJawModel strict = m;
  strict.ood_latent_sd_n = 1e-9;
  ASSERT_TRUE(p.load(strict, GpVarianceMode::kExact, err)) << err;
  p.predict({0.1, 0.0, 0, 0}, out);
  EXPECT_FALSE(out.out_of_range);
  EXPECT_TRUE(out.out_of_distribution);
}

TEST(GpPredictor, sigmaFarFromDataApproachesPriorPlusNoise) {
  std::vector<double> x, y;
  synthetic(100, 14, x, y);
  const GpJawModel m = est::trainJaw(x, y, 2, fixedConfig(est::paperHyper(2)));
  GpJawPredictor p;
  std::string err;
  ASSERT_TRUE(p.load(m, GpVarianceMode::kExact, err)) << err;
  GpPrediction out;
  p.predict({50.0, 5.0, 0, 0}, out);
  EXPECT_NEAR(out.mean_n, m.norm.output_mean_n, 1e-9);
  EXPECT_NEAR(out.sigma_n, m.norm.output_scale_n * std::sqrt(0.09 + 0.36), 1e-9);
}

TEST(GpPredictor, loadRejectsInconsistentModels) {
  std::vector<double> x, y;
  synthetic(20, 15, x, y);
  const GpJawModel good = est::trainJaw(x, y, 2, fixedConfig(est::paperHyper(2)));
  GpJawPredictor p;
  std::string err;
  GpJawModel m = good;
  m.alpha.pop_back();
  EXPECT_FALSE(p.load(m, GpVarianceMode::kExact, err));
  m = good;
  m.chol[0] = -1.0;
  EXPECT_FALSE(p.load(m, GpVarianceMode::kExact, err));
  m = good;
  m.hyper.noise_sd = std::nan("");
  EXPECT_FALSE(p.load(m, GpVarianceMode::kExact, err));
  m = good;
  m.dims = 5;
  EXPECT_FALSE(p.load(m, GpVarianceMode::kExact, err));
  EXPECT_FALSE(p.loaded());
  EXPECT_TRUE(p.load(good, GpVarianceMode::kExact, err)) << err;
}

// ---- training helpers
// ----------------------------------------------------------------------------------------

TEST(GpTrain, rejectsMoreThanTheCompileTimeMaximum) {
  std::vector<double> x, y;
  synthetic(est::kGpMaxPoints + 1, 16, x, y);
  EXPECT_THROW((void)est::trainJaw(x, y, 2, fixedConfig(est::paperHyper(2))), std::invalid_argument);
}

TEST(GpTrain, subsetKeepsTheExtremesAndRespectsTheMaximum) {
  std::vector<double> x, y;
  synthetic(3000, 17, x, y);
  const auto norm = est::computeStandardisation(x, y, 2);
  const auto idx = est::selectSubset(x, 2, norm, 200);
  ASSERT_EQ(idx.size(), 200u);
  double lo = 1e9, hi = -1e9, all_lo = 1e9, all_hi = -1e9;
  for (std::size_t i : idx) lo = std::min(lo, x[2 * i]), hi = std::max(hi, x[2 * i]);
  for (std::size_t i = 0; i < 3000; ++i)
    all_lo = std::min(all_lo, x[2 * i]), all_hi = std::max(all_hi, x[2 * i]);
  EXPECT_LT(lo - all_lo, 0.05);
  EXPECT_LT(all_hi - hi, 0.05);
  for (std::size_t k = 1; k < idx.size(); ++k) EXPECT_LT(idx[k - 1], idx[k]);
}

TEST(GpTrain, couplingFitRecoversTheSlope) {
  std::mt19937_64 rng(18);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<double> jaw, wrist;
  for (int i = 0; i < 2000; ++i) {
    const double w = 0.5 * std::sin(0.01 * i);
    wrist.push_back(w);
    jaw.push_back(0.3 + 0.42 * w + 0.1 * std::sin(0.037 * i) + 1e-3 * n01(rng));
  }
  EXPECT_NEAR(est::fitCoupling(jaw, wrist), 0.42, 0.02);
  EXPECT_EQ(est::fitCoupling(jaw, std::vector<double>(2000, 0.1)), 0.0);
  // A held wrist twitching by a few encoder counts (≈ 1e-4 rad) that happen to correlate with the jaw: no
  // slope is fitted from it.
  std::vector<double> held(2000);
  for (std::size_t i = 0; i < held.size(); ++i)
    held[i] = 0.1 + 1e-4 * std::sin(0.037 * static_cast<double>(i));
  EXPECT_EQ(est::fitCoupling(jaw, held), 0.0);
  std::vector<double> small(2000);
  for (std::size_t i = 0; i < small.size(); ++i) small[i] = 0.02 * wrist[i];  // 7e-3 rad RMS: still held
  EXPECT_EQ(est::fitCoupling(jaw, small), 0.0);
  for (std::size_t i = 0; i < small.size(); ++i) small[i] = 0.1 * wrist[i];  // 0.035 rad RMS: fitted
  EXPECT_NEAR(est::fitCoupling(jaw, small), 4.2, 0.5);
}

TEST(GpTrain, blockedCvScoreOfUncorrelatedBlocksIsThePriorDensity) {
  // With ℓ tiny, held-out points are uncorrelated with the training blocks: mean 0, variance σ_f² + σ_n².
  Eigen::MatrixXd xs(12, 1);
  Eigen::VectorXd ys(12);
  for (Eigen::Index i = 0; i < 12; ++i) {
    xs(i, 0) = 0.5 * static_cast<double>(i);
    ys(i) = std::sin(1.3 * static_cast<double>(i));
  }
  GpHyper h = est::paperHyper(1);
  h.length_scale[0] = 1e-3;
  const double v = h.signal_sd * h.signal_sd + h.noise_sd * h.noise_sd;
  double want = 0.0;
  for (Eigen::Index i = 0; i < 12; ++i) want += 0.5 * std::log(2.0 * M_PI * v) + 0.5 * ys(i) * ys(i) / v;
  EXPECT_NEAR(est::blockedCvScore(xs, ys, h, 3), want / 12.0, 1e-12);
}

TEST(GpTrain, blockedCvRmseIsTheHeldOutErrorOfEachBlockInNewtons) {
  // 12 time-ordered points, 3 blocks: the held-out mean of each block from the textbook formula
  // k_*ᵀ (K + σ_n² I)⁻¹ y over the other two blocks, against blockedCv and blockedCvRmseN.
  est::GpJawModel m;
  m.dims = 1;
  for (int i = 0; i < 12; ++i) {
    m.inputs.push_back(0.3 * i);
    m.targets.push_back(2.0 + 1.5 * std::sin(0.7 * i));  // [N]
  }
  m.norm = est::computeStandardisation(m.inputs, m.targets, 1);
  m.hyper = est::paperHyper(1);
  Eigen::MatrixXd xs;
  Eigen::VectorXd ys;
  est::standardise(m.inputs, m.targets, 1, m.norm, xs, ys);
  // Off the diagonal kernelMatrix is k(x_i, x_j) alone: K(held, train) is k_*ᵀ of every held-out point.
  const Eigen::MatrixXd k = est::kernelMatrix(xs, m.hyper);
  double se = 0.0;
  for (int f = 0; f < 3; ++f) {
    std::vector<Eigen::Index> train, held;
    for (Eigen::Index i = 0; i < 12; ++i) (i / 4 == f ? held : train).push_back(i);
    const Eigen::VectorXd mean = k(held, train) * (k(train, train).inverse() * ys(train));
    se += (ys(held) - mean).squaredNorm();
  }
  const est::GpCvScore cv = est::blockedCv(xs, ys, m.hyper, 3);
  EXPECT_NEAR(cv.rmse, std::sqrt(se / 12.0), 1e-12);
  EXPECT_EQ(cv.nlpd, est::blockedCvScore(xs, ys, m.hyper, 3));  // one computation, two figures
  EXPECT_NEAR(est::blockedCvRmseN(m, 3), std::sqrt(se / 12.0) * m.norm.output_scale_n, 1e-12);

  // With ℓ tiny every held-out prediction is the training mean: the RMSE is the targets' population SD [N].
  m.hyper.length_scale[0] = 1e-3;
  double mean_n = 0.0, var_n = 0.0;
  for (double y : m.targets) mean_n += y / 12.0;
  for (double y : m.targets) var_n += (y - mean_n) * (y - mean_n) / 12.0;
  EXPECT_NEAR(est::blockedCvRmseN(m, 3), std::sqrt(var_n), 1e-12);
}

// The failure blocked CV exists for: each "grasp" (a block of 20 consecutive points) has its own value of an
// input b and an offset the inputs do not explain. The LML treats the points as independent and memorises the
// offsets through a short length scale on b; blocked CV holds out whole grasps, finds that b does not
// generalise, and predicts new grasps better.
TEST(GpTrain, blockedCvGeneralisesToNewGraspsWhereTheLmlMemorises) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n01(0.0, 1.0);
  const auto grasps = [&](int count, std::vector<double>& x, std::vector<double>& y) {
    for (int g = 0; g < count; ++g) {
      const double b = n01(rng), offset = 0.3 * n01(rng);
      for (int i = 0; i < 20; ++i) {
        const double a = -2.0 + 0.2 * i + 0.05 * n01(rng);
        x.push_back(a);
        x.push_back(b + 0.01 * n01(rng));
        y.push_back(std::sin(a) + offset + 0.05 * n01(rng));
      }
    }
  };
  std::vector<double> x, y, xt, yt;
  grasps(12, x, y);
  grasps(30, xt, yt);
  GpTrainConfig lml;
  lml.initial = est::paperHyper(2);
  GpTrainConfig cv = lml;
  cv.cross_validate = true;
  const GpJawModel a = est::trainJaw(x, y, 2, lml);
  const GpJawModel b = est::trainJaw(x, y, 2, cv);
  const auto heldOutRmse = [&](const GpJawModel& m) {
    GpJawPredictor p;
    std::string err;
    EXPECT_TRUE(p.load(m, GpVarianceMode::kExact, err)) << err;
    double s = 0.0;
    for (std::size_t i = 0; i < yt.size(); ++i) {
      GpPrediction r;
      p.predict({xt[2 * i], xt[2 * i + 1], 0.0, 0.0}, r);
      s += (r.mean_n - yt[i]) * (r.mean_n - yt[i]);
    }
    return std::sqrt(s / static_cast<double>(yt.size()));
  };
  const double rmse_lml = heldOutRmse(a), rmse_cv = heldOutRmse(b);
  std::printf("l_b: LML %.3f, CV %.3f; held-out RMSE: LML %.3f, CV %.3f\n", a.hyper.length_scale[1],
              b.hyper.length_scale[1], rmse_lml, rmse_cv);
  EXPECT_GT(b.hyper.length_scale[1], 4.0 * a.hyper.length_scale[1]);
  EXPECT_LT(rmse_cv, 0.9 * rmse_lml);
}

// ---- features and the Estimator
// ------------------------------------------------------------------------------

TEST(GpFeatureBuilder, buildsPublishedAndCompensatedInputs) {
  est::GpFeatureConfig c;
  c.kind = est::EstimatorKind::kGp3;
  c.coupling_compensation = true;
  c.coupling_rad_rad = {0.5, -0.25};
  c.wrist_input = true;
  est::GpFeatureBuilder b(c);
  EXPECT_EQ(b.dims(), 4u);
  est::CycleInput in;
  in.position_rad = {0.0, 0.4, 1.0, 2.0};
  in.torque_nm = {0.0, 0.0, 0.01, 0.02};
  std::array<GpVector, 2> x;
  b.build(in, x);
  EXPECT_DOUBLE_EQ(x[0][0], 1.0 - 0.5 * 0.4);
  EXPECT_DOUBLE_EQ(x[1][0], 2.0 + 0.25 * 0.4);
  EXPECT_DOUBLE_EQ(x[0][1], 0.01);
  EXPECT_DOUBLE_EQ(x[0][2], 0.0);  // first filter sample: zero velocity
  EXPECT_DOUBLE_EQ(x[1][3], 0.4);
  for (int k = 1; k < 500; ++k) {
    in.position_rad[2] = 1.0 + 0.3 * k * 1e-3;
    b.build(in, x);
  }
  EXPECT_NEAR(x[0][2], 0.3, 1e-3);  // GP3's q̇_m from the velocity filter
  est::GpFeatureConfig p;           // published GP2: (q_m, Γ) only
  est::GpFeatureBuilder b2(p);
  b2.build(in, x);
  EXPECT_EQ(b2.dims(), 2u);
  EXPECT_DOUBLE_EQ(x[0][0], in.position_rad[2]);
}

TEST(RestInputOperator, playFollowsReversalsAndSaturatesAtTheHalfWidth) {
  est::RestInputOperator r(est::RestInput::kPlay, 0.1);
  EXPECT_DOUBLE_EQ(r.update(1.0, 0.0), 0.0);      // starts in the middle of the band
  EXPECT_NEAR(r.update(1.05, 0.0), 0.05, 1e-15);  // forward inside the band
  EXPECT_NEAR(r.update(1.5, 0.0), 0.1, 1e-15);    // saturated at +S
  EXPECT_NEAR(r.update(2.0, 0.0), 0.1, 1e-15);
  EXPECT_NEAR(r.update(1.95, 0.0), 0.05, 1e-15);  // reversal: travel since it, from +S down
  EXPECT_NEAR(r.update(1.8, 0.0), -0.1, 1e-15);   // through the whole band to −S
  EXPECT_NEAR(r.update(1.0, 0.0), -0.1, 1e-15);
  EXPECT_NEAR(r.update(1.02, 0.0), -0.08, 1e-15);  // forward again from −S
  EXPECT_NEAR(r.update(1.02, 5.0), -0.08, 1e-15);  // torque does not enter the play
  EXPECT_TRUE(std::isnan(r.update(std::nan(""), 0.0)));
  EXPECT_NEAR(r.update(1.03, 0.0), -0.07, 1e-15);  // a NaN left the state alone
  r.reset();
  EXPECT_DOUBLE_EQ(r.update(-3.0, 0.0), 0.0);
}

TEST(RestInputOperator, travelTorqueFollowsTheMovingMotorAndHoldsAtRest) {
  est::RestInputOperator r(est::RestInput::kTravelTorque, 0.05);
  // Before the motor has moved there is no memory: the present torque.
  EXPECT_DOUBLE_EQ(r.update(0.0, 0.2), 0.2);
  EXPECT_DOUBLE_EQ(r.update(0.0, 0.3), 0.3);
  EXPECT_FALSE(r.warm());
  // Moving 0.01 rad a cycle at Γ_k = 0.1 k: the travel-weighted mean of Γ over the travel so far until L...
  double sum = 0.0;
  for (int k = 1; k <= 5; ++k) {
    sum += 0.1 * k;
    EXPECT_NEAR(r.update(0.01 * k, 0.1 * k), sum / k, 1e-12) << k;
    EXPECT_EQ(r.warm(), k == 5) << k;
  }
  // ...then over the last L: a = 0.01 / 0.05, m → Γ geometrically.
  double m = sum / 5;
  for (int k = 6; k <= 60; ++k) {
    m += 0.2 * (-0.1 - m);
    EXPECT_NEAR(r.update(0.01 * k, -0.1), m, 1e-12) << k;
  }
  EXPECT_NEAR(m, -0.1, 1e-4);
  // At rest the drive torque drops anywhere inside the friction band: the memory holds the moving torque.
  for (int k = 0; k < 100; ++k) EXPECT_NEAR(r.update(0.6, -0.05 + 0.001 * k), m, 1e-15);
  // One step of more than L takes Γ whole.
  EXPECT_DOUBLE_EQ(r.update(0.7, -0.3), -0.3);
  EXPECT_TRUE(std::isnan(r.update(0.8, std::numeric_limits<double>::infinity())));
  EXPECT_DOUBLE_EQ(r.update(0.7, 0.7), -0.3);  // the state (Γ and q) survived the bad sample
  r.reset();
  EXPECT_FALSE(r.warm());
  EXPECT_DOUBLE_EQ(r.update(2.0, 0.4), 0.4);
}

TEST(GpFeatureBuilder, restInputIsLastAndKeepsItsStateOverLostCyclesUntilReset) {
  for (const est::RestInput kind : {est::RestInput::kTravelTorque, est::RestInput::kPlay}) {
    SCOPED_TRACE(est::toString(kind));
    est::GpFeatureConfig c;
    c.kind = est::EstimatorKind::kGp3;
    c.rest_input = kind;
    c.rest_travel_rad = 0.03;
    est::GpFeatureBuilder b(c);
    ASSERT_EQ(b.dims(), 4u);
    // The reference: one operator per jaw fed only the cycles that arrived.
    std::array<est::RestInputOperator, 2> ref{est::RestInputOperator(kind, 0.03),
                                              est::RestInputOperator(kind, 0.03)};
    est::CycleInput in;
    in.dt_s = 1e-3;
    std::array<GpVector, 2> x;
    std::size_t allocations = 0;
    for (int k = 0; k < 400; ++k) {
      in.position_rad = {0.0, 0.1, 0.2 * std::sin(0.03 * k), -0.1 * std::sin(0.02 * k)};
      in.torque_nm = {0.0, 0.0, 0.05 * std::cos(0.03 * k), 0.01 * k};
      gripforce::test::AllocationScope scope;
      if (k % 7 == 3) {
        b.skip(1e-3);  // lost: the operators see nothing
        allocations += scope.count();
        continue;
      }
      b.build(in, x);
      allocations += scope.count();
      for (std::size_t j = 0; j < 2; ++j)
        EXPECT_EQ(x[j][3], ref[j].update(in.position_rad[2 + j], in.torque_nm[2 + j])) << k;
    }
    EXPECT_EQ(allocations, 0u);
    b.reset();
    b.build(in, x);  // restarted: m_0 = Γ_0, or p_0 = q_0 (output 0)
    EXPECT_DOUBLE_EQ(x[1][3], kind == est::RestInput::kPlay ? 0.0 : in.torque_nm[3]);
    c.wrist_input = true;  // 5 inputs: more than a model holds
    EXPECT_FALSE(c.fitsMaxDims());
    c.kind = est::EstimatorKind::kGp2;
    EXPECT_TRUE(c.fitsMaxDims());
    EXPECT_EQ(c.dims(), 4u);
  }
  est::RestInput r;
  EXPECT_TRUE(est::parseRestInput("play", r));
  EXPECT_EQ(r, est::RestInput::kPlay);
  EXPECT_TRUE(est::parseRestInput("torque", r));
  EXPECT_EQ(r, est::RestInput::kTravelTorque);
  EXPECT_FALSE(est::parseRestInput("none", r));
  EXPECT_FALSE(est::parseRestInput("Play", r));
}

TEST(GpEstimator, stepIsAllocationFreeAndMatchesThePredictor) {
  std::vector<double> x, y;
  synthetic(200, 19, x, y);
  est::GpModel model;
  model.features.kind = est::EstimatorKind::kGp2;
  model.jaws[0] = est::trainJaw(x, y, 2, fixedConfig(est::paperHyper(2)));
  synthetic(150, 20, x, y);
  model.jaws[1] = est::trainJaw(x, y, 2, fixedConfig(est::paperHyper(2)));
  est::GpEstimator e;
  std::string err;
  ASSERT_TRUE(e.load(model, GpVarianceMode::kExact, err)) << err;
  EXPECT_EQ(e.kind(), est::EstimatorKind::kGp2);
  est::CycleInput in;
  in.position_rad = {0.0, 0.0, 0.2, 0.3};
  in.torque_nm = {0.0, 0.0, 0.01, -0.02};
  est::CycleOutput out;
  {
    gripforce::test::AllocationScope scope;
    for (int i = 0; i < 50; ++i) e.step(in, out);
    EXPECT_EQ(e.skip(1e-3), (est::JawFlags{0, 0}));
    EXPECT_EQ(scope.count(), 0u);
  }
  e.step(in, out);
  GpJawPredictor p;
  ASSERT_TRUE(p.load(model.jaws[1], GpVarianceMode::kExact, err));
  GpPrediction ref;
  p.predict({0.3, -0.02, 0, 0}, ref);
  EXPECT_EQ(out[1].force_n, ref.mean_n);
  EXPECT_EQ(out[1].sigma_n, ref.sigma_n);
  EXPECT_TRUE(out[1].flags & est::est_flags::kValid);
  model.features.kind = est::EstimatorKind::kGp3;  // dims mismatch: 3 inputs expected
  EXPECT_FALSE(e.load(model, GpVarianceMode::kExact, err));
}

// ---- σ of the true force and the OOD threshold (est::calibrateJaw, docs/gp.md "Honest σ")
// ----------------------------------------------------------------------------------------------------

namespace {
/// Share of a jaw's blocked-CV points within ±3σ for a given κ (the definition, recomputed here).
double cvCoverage(const GpJawModel& m, double kappa, std::size_t folds = 5) {
  Eigen::MatrixXd xs;
  Eigen::VectorXd ys;
  est::standardise(m.inputs, m.targets, m.dims, m.norm, xs, ys);
  std::vector<est::GpCvPoint> pts;
  (void)est::blockedCv(xs, ys, m.hyper, folds, &pts);
  const double ss = m.sensor_noise_sd_n / m.norm.output_scale_n;
  const double sm2 = m.hyper.noise_sd * m.hyper.noise_sd - ss * ss;
  std::size_t in = 0;
  for (const est::GpCvPoint& p : pts)
    if (p.error * p.error <= 9.0 * (kappa * kappa * (p.latent_var + sm2) + ss * ss)) ++in;
  return static_cast<double>(in) / static_cast<double>(pts.size());
}
}  // namespace

TEST(GpCalibration, sigmaScaleIsTheSmallestReachingTheTargetCoverage) {
  std::vector<double> x, y;
  synthetic(300, 41, x, y);
  for (std::size_t i = 0; i < y.size(); i += 9) y[i] += 0.8;  // outliers the GP's σ_n does not expect
  for (double target : {0.95, 0.99, 0.995}) {
    GpTrainConfig c;
    c.cross_validate = true;
    c.initial = est::paperHyper(2);
    c.sigma_coverage = target;
    est::GpCalibration cal;
    const GpJawModel m = est::trainJaw(x, y, 2, c, {}, &cal);
    EXPECT_EQ(cal.points, 300u);
    EXPECT_EQ(cal.sigma_scale, m.sigma_scale);
    EXPECT_GE(cal.coverage_after, target) << target;
    EXPECT_NEAR(cvCoverage(m, m.sigma_scale), cal.coverage_after, 1e-12);
    EXPECT_NEAR(cvCoverage(m, 1.0), cal.coverage_before, 1e-12);
    if (m.sigma_scale > est::kMinSigmaScale) {
      EXPECT_LT(cvCoverage(m, 0.99 * m.sigma_scale), target) << target;
    }
  }
}

TEST(GpCalibration, trueForceSigmaLeavesTheSensorNoiseOutAndScalesTheRest) {
  std::vector<double> x, y;
  synthetic(200, 42, x, y);
  GpTrainConfig c = fixedConfig(est::paperHyper(2));
  c.calibrate_sigma = true;
  c.sensor_noise_sd_n = 0.05;
  const GpJawModel m = est::trainJaw(x, y, 2, c);
  EXPECT_NEAR(m.sensor_noise_sd_n, 0.05, 1e-15);
  GpJawPredictor p;
  std::string err;
  ASSERT_TRUE(p.load(m, GpVarianceMode::kExact, err)) << err;
  const double sy = m.norm.output_scale_n;
  const double ss = 0.05 / sy;
  for (const GpVector& xi :
       {GpVector{0.0, 0.0, 0, 0}, GpVector{0.55, 0.04, 0, 0}, GpVector{5.0, 1.0, 0, 0}}) {
    GpPrediction out;
    p.predict(xi, out);
    const double var_f = out.latent_sd_n * out.latent_sd_n / (sy * sy);
    EXPECT_NEAR(out.sigma_n, sy * m.sigma_scale * std::sqrt(var_f + 0.36 - ss * ss), 1e-12);
  }
  // A sensor noisier than the GP's whole σ_n leaves no model error: σ is κ times the latent σ.
  c.sensor_noise_sd_n = 1e3;
  const GpJawModel quiet = est::trainJaw(x, y, 2, c);
  EXPECT_NEAR(quiet.sensor_noise_sd_n, 0.6 * quiet.norm.output_scale_n, 1e-12);
  ASSERT_TRUE(p.load(quiet, GpVarianceMode::kExact, err)) << err;
  GpPrediction out;
  p.predict({0.1, 0.0, 0, 0}, out);
  EXPECT_NEAR(out.sigma_n, quiet.sigma_scale * out.latent_sd_n, 1e-12);
}

TEST(GpCalibration, oodThresholdFlagsAGapInsideTheBoxButNoTrainingInput) {
  // Positions in [-0.4, -0.1] and [0.3, 0.6]: the box spans the gap, the box test cannot see it.
  std::vector<double> x, y;
  synthetic(400, 43, x, y);
  std::vector<double> gx, gy;
  for (std::size_t i = 0; i < y.size(); ++i) {
    if (x[2 * i] > -0.1 && x[2 * i] < 0.3) continue;
    gx.push_back(x[2 * i]);
    gx.push_back(x[2 * i + 1]);
    gy.push_back(y[i]);
  }
  GpTrainConfig c;
  c.cross_validate = true;
  c.initial = est::paperHyper(2);
  est::GpCalibration cal;
  const GpJawModel m = est::trainJaw(gx, gy, 2, c, {}, &cal);
  EXPECT_EQ(cal.ood_latent_sd_n, m.ood_latent_sd_n);
  EXPECT_LT(m.ood_latent_sd_n, m.hyper.signal_sd * m.norm.output_scale_n);
  GpJawPredictor p;
  std::string err;
  ASSERT_TRUE(p.load(m, GpVarianceMode::kExact, err)) << err;
  std::size_t flagged = 0;
  for (std::size_t i = 0; i < m.size(); ++i) {
    GpPrediction out;
    p.predict({m.inputs[2 * i], m.inputs[2 * i + 1], 0, 0}, out);
    flagged += out.out_of_distribution ? 1 : 0;
  }
  EXPECT_EQ(flagged, 0u);
  GpPrediction gap;
  p.predict({0.1, 0.0, 0, 0}, gap);
  EXPECT_FALSE(gap.out_of_range);
  EXPECT_TRUE(gap.out_of_distribution) << gap.latent_sd_n << " vs " << m.ood_latent_sd_n;
  // --ood-quantile 1: the box alone.
  c.ood_cv_quantile = 1.0;
  const GpJawModel box = est::trainJaw(gx, gy, 2, c);
  ASSERT_TRUE(p.load(box, GpVarianceMode::kExact, err)) << err;
  p.predict({0.1, 0.0, 0, 0}, gap);
  EXPECT_FALSE(gap.out_of_distribution);
}
