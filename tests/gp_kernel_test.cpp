// SPDX-License-Identifier: MIT
// The one SE kernel (estimators/gp_kernel.hpp): its scalar definition against RA-L 2017 Eq. 6, the
// standardisation, the predictor's generic and AVX2 rows against the scalar kernel, and training's order of
// r² against the run time's.
#include "estimators/gp_kernel.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "estimators/gp_train.hpp"

namespace est = gripforce::est;

namespace {

constexpr double kU = 0x1p-53;  // unit roundoff of float64

/// np points (a multiple of 4) of d scaled inputs, dim-major as the predictor stores them, spread so that
/// r² to a query near the origin runs from 0 to beyond exp's clamp at −700 (r² > 1400).
struct Row {
  std::size_t np = 0, d = 0;
  std::vector<double> z, alpha, zq;
};

Row randomRow(std::size_t np, std::size_t d, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> unit(0.0, 1.0);
  std::uniform_real_distribution<double> spread(0.0, 1.0);
  Row r;
  r.np = np;
  r.d = d;
  r.z.resize(np * d);
  r.alpha.resize(np);
  r.zq.resize(d);
  for (std::size_t i = 0; i < np; ++i) {
    // Most points within a few length scales (where the mean is made), some far out.
    const double radius = i % 16 == 15 ? 30.0 : 4.0 * spread(rng);
    for (std::size_t c = 0; c < d; ++c) r.z[c * np + i] = radius * unit(rng) / std::sqrt(double(d));
    r.alpha[i] = 3.0 * unit(rng);
  }
  for (std::size_t c = 0; c < d; ++c) r.zq[c] = 0.5 * unit(rng);
  return r;
}

/// The header's scalar kernel between the query and point i.
double scalarKernel(const Row& r, std::size_t i, double signal_var) {
  return est::seKernel(est::seScaledSquaredDistance(r.zq.data(), r.z.data() + i, r.d, 1, r.np), signal_var);
}

}  // namespace

TEST(GpKernel, scalarKernelIsTheSquaredExponentialOfRaL2017Eq6) {
  // k = σ_f² exp(−½ Σ_d (x_d − x'_d)²/ℓ_d²) with σ_f = 0.3, ℓ = (1.2, 0.5), Δ = (0.6, −0.25) standardised.
  const double want = 0.09 * std::exp(-0.5 * (0.36 / 1.44 + 0.0625 / 0.25));
  const double xa[2] = {0.1, 0.05}, xb[2] = {-0.5, 0.3};
  const double inv_l2[2] = {est::inverseSquaredLength(1.2), est::inverseSquaredLength(0.5)};
  EXPECT_NEAR(est::seKernel(est::seStandardisedSquaredDistance(xa, xb, 2, 1, inv_l2), 0.09), want, 1e-17);
  const double za[2] = {xa[0] / 1.2, xa[1] / 0.5}, zb[2] = {xb[0] / 1.2, xb[1] / 0.5};
  EXPECT_NEAR(est::seKernel(est::seScaledSquaredDistance(za, zb, 2), 0.09), want, 1e-17);
  EXPECT_EQ(est::seKernel(0.0, 0.09), 0.09);  // k(x, x) = σ_f²
  EXPECT_EQ(est::seCorrelation(0.0), 1.0);
  EXPECT_EQ(est::kSeExponent, -0.5);
}

TEST(GpKernel, standardisationIsThePopulationMeanAndSdAndScaledInputsDivideByTheLengthScale) {
  // Inputs (1, 10), (3, 10), (5, 10): μ = (3, 10), population SD = (√(8/3), 0 → 1); targets 2, 4, 9.
  const std::vector<double> x = {1, 10, 3, 10, 5, 10};
  const std::vector<double> y = {2, 4, 9};
  const est::GpStandardisation s = est::computeStandardisation(x, y, 2);
  EXPECT_DOUBLE_EQ(s.input_mean[0], 3.0);
  EXPECT_DOUBLE_EQ(s.input_scale[0], std::sqrt(8.0 / 3.0));
  EXPECT_DOUBLE_EQ(s.input_mean[1], 10.0);
  EXPECT_EQ(s.input_scale[1], 1.0);  // constant input: scale 1, standardises to 0
  EXPECT_DOUBLE_EQ(s.output_mean_n, 5.0);
  EXPECT_DOUBLE_EQ(s.output_scale_n, std::sqrt(26.0 / 3.0));
  EXPECT_DOUBLE_EQ(est::standardisedInput(5.0, s, 0), 2.0 / std::sqrt(8.0 / 3.0));
  EXPECT_EQ(est::standardisedInput(10.0, s, 1), 0.0);
  EXPECT_DOUBLE_EQ(est::standardisedTarget(9.0, s), 4.0 / std::sqrt(26.0 / 3.0));
  est::GpHyper h;
  h.length_scale = {1.2, 0.7, 0, 0};
  for (double v : {-4.0, 0.0, 2.5}) {
    const double z = est::scaledInput(v, s.input_mean[0], est::scaledInputFactor(s, h, 0));
    EXPECT_NEAR(z, est::standardisedInput(v, s, 0) / 1.2, 4 * kU * std::fabs(z)) << v;
  }
}

TEST(GpKernel, genericRowIsTheScalarKernelExactly) {
  for (std::size_t d = 1; d <= est::kGpMaxDims; ++d) {
    const Row r = randomRow(64, d, 100 + d);
    std::vector<double> k(r.np);
    const double mean =
        est::seKernelRowGeneric(r.z.data(), r.np, d, r.zq.data(), 0.7, r.alpha.data(), k.data());
    double want_mean = 0.0;
    for (std::size_t i = 0; i < r.np; ++i) {
      ASSERT_EQ(k[i], scalarKernel(r, i, 0.7)) << "d " << d << " point " << i;
      want_mean += k[i] * r.alpha[i];
    }
    EXPECT_EQ(mean, want_mean) << d;
  }
}

// The AVX2 row differs from the scalar kernel by rounding only. Per point, with u = 2⁻⁵³:
//   r² by FMA against separate multiply-adds: each within γ_d r² of the exact value, so they differ by at
//   most 2d·u·r², and exp(−½ r²) turns that into a relative 2d·u·r²·½ = d·u·r²; exp by the polynomial and by
//   libm are each within ~1 ulp (2u), and each multiply by σ_f² adds u:  |δk_i| ≤ (d·r² + 8)·u·k_i.
// Beyond r² = 1400 the polynomial's argument is clamped at −700: both values are below σ_f²·e⁻⁷⁰⁰ ≈ 1e−304.
// The means then differ by at most Σ|α_i||δk_i| plus the different summation order, ≤ 2·np·u·Σ|k_i α_i|.
TEST(GpKernel, avx2RowEqualsTheScalarKernelToRoundingWhereTheCpuHasAvx2) {
  if (!est::cpuHasAvx2Fma()) {
    GTEST_SKIP() << "this CPU has no AVX2+FMA: the AVX2 row cannot run here and is NOT tested; the predictor "
                    "uses the generic row, which genericRowIsTheScalarKernelExactly checks";
  }
  EXPECT_EQ(est::seKernelRow(), &est::seKernelRowAvx2);
  double worst_ratio = 0.0;
  for (std::size_t d = 1; d <= est::kGpMaxDims; ++d) {
    for (std::uint64_t seed = 0; seed < 20; ++seed) {
      const Row r = randomRow(256, d, 1000 * d + seed);
      const double sf2 = 0.09 + 0.1 * static_cast<double>(seed);
      std::vector<double> k(r.np), kg(r.np);
      const double mean =
          est::seKernelRowAvx2(r.z.data(), r.np, d, r.zq.data(), sf2, r.alpha.data(), k.data());
      const double mean_g =
          est::seKernelRowGeneric(r.z.data(), r.np, d, r.zq.data(), sf2, r.alpha.data(), kg.data());
      double mean_tol = 0.0, abs_sum = 0.0;
      for (std::size_t i = 0; i < r.np; ++i) {
        const double want = scalarKernel(r, i, sf2);
        ASSERT_EQ(kg[i], want);
        const double r2 = est::seScaledSquaredDistance(r.zq.data(), r.z.data() + i, d, 1, r.np);
        const double tol = r2 > 1400.0 ? sf2 * 1e-300 : (static_cast<double>(d) * r2 + 8.0) * kU * want;
        ASSERT_LE(std::fabs(k[i] - want), tol)
            << "d " << d << " seed " << seed << " point " << i << " r² " << r2;
        if (tol > 0.0) worst_ratio = std::max(worst_ratio, std::fabs(k[i] - want) / tol);
        mean_tol += std::fabs(r.alpha[i]) * tol;
        abs_sum += std::fabs(want * r.alpha[i]);
      }
      mean_tol += 2.0 * static_cast<double>(r.np) * kU * abs_sum;
      EXPECT_LE(std::fabs(mean - mean_g), mean_tol) << "d " << d << " seed " << seed;
    }
  }
  std::printf("AVX2 row against the scalar kernel: largest |δk| is %.2f of the stated bound\n", worst_ratio);
}

// seCorrelations (training's K, column segments of any length): every element, the 1..3 of a tail included,
// is exp(−½ r²) to a few ulp of std::exp where the AVX2 polynomial runs, and exactly seCorrelation elsewhere.
TEST(GpKernel, seCorrelationsIsTheCorrelationOfEachElementForEveryLength) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> r2(0.0, 60.0);
  for (std::size_t n = 0; n <= 13; ++n) {
    std::vector<double> v(n), want(n);
    for (std::size_t i = 0; i < n; ++i) {
      v[i] = i == 0 ? 0.0 : r2(rng);
      want[i] = est::seCorrelation(v[i]);
    }
    est::seCorrelations(v.data(), n);
    for (std::size_t i = 0; i < n; ++i) {
      if (est::cpuHasAvx2Fma())
        EXPECT_LE(std::fabs(v[i] - want[i]), 4.0 * kU * want[i]) << "n " << n << " element " << i;
      else
        EXPECT_EQ(v[i], want[i]) << "n " << n << " element " << i;
    }
    if (n > 0) {
      EXPECT_EQ(v[0], 1.0);  // r² = 0: exactly 1, the diagonal of E
    }
  }
}

// Training evaluates r² from standardised inputs with ℓ⁻² per term, the predictor from scaled inputs z. On
// the same data the two kernel matrices agree to rounding: with |z| ≤ 10 and r² ≤ 60 here, relative 1e-13.
TEST(GpKernel, trainingAndRunTimeOrdersOfTheKernelAgree) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> q(0.2, 0.3), tau(0.0, 0.02), v(0.0, 1.5);
  const std::size_t n = 60, d = 3;
  std::vector<double> x, y;
  for (std::size_t i = 0; i < n; ++i) {
    x.insert(x.end(), {q(rng), tau(rng), v(rng)});
    y.push_back(q(rng));
  }
  const est::GpStandardisation s = est::computeStandardisation(x, y, d);
  est::GpHyper h;
  h.length_scale = {0.8, 1.3, 2.1, 0};
  h.signal_sd = 0.7;
  h.noise_sd = 0.1;
  Eigen::MatrixXd xs;
  Eigen::VectorXd ys;
  est::standardise(x, y, d, s, xs, ys);
  const Eigen::MatrixXd k = est::kernelMatrix(xs, h);
  std::vector<double> z(n * d);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t c = 0; c < d; ++c)
      z[i * d + c] = est::scaledInput(x[i * d + c], s.input_mean[c], est::scaledInputFactor(s, h, c));
  double worst = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = 0; j < n; ++j) {
      const double run_time =
          est::seKernel(est::seScaledSquaredDistance(&z[i * d], &z[j * d], d), 0.49) + (i == j ? 0.01 : 0.0);
      const double training = k(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j));
      worst = std::max(worst, std::fabs(run_time - training) / training);
    }
  }
  EXPECT_LE(worst, 1e-13);
  std::printf("largest relative difference of the two kernel orders: %.3g\n", worst);
}
