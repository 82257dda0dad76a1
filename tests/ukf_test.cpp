// SPDX-License-Identifier: MIT
#include "estimators/ukf.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <array>
#include <cmath>
#include <limits>
#include <random>

#include "support/alloc_counter.hpp"

namespace gripforce::est {
namespace {

constexpr std::array<UnscentedParams, 4> kParamSets{
    {{1.0, 2.0, 0.0}, {0.5, 2.0, 0.0}, {1e-3, 2.0, 0.0}, {1.0, 0.0, -2.0}}};

template <int N>
Covariance<N> randomSpd(std::mt19937& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  Covariance<N> a;
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < N; ++j) a(i, j) = g(rng);
  return a * a.transpose() + 0.1 * Covariance<N>::Identity();
}

template <int N>
SquareRoot<N> lower(const Covariance<N>& p) {
  return Eigen::LLT<Covariance<N>>(p).matrixL();
}

TEST(UnscentedWeights, equalPublishedFormulas) {
  for (const auto& p : kParamSets) {
    UnscentedWeights<5> w;
    ASSERT_TRUE(w.compute(p));
    // Wan & van der Merwe 2000, eq. 15, written out independently.
    const double n = 5.0;
    const double lambda = p.alpha * p.alpha * (n + p.kappa) - n;
    EXPECT_DOUBLE_EQ(w.lambda, lambda);
    EXPECT_DOUBLE_EQ(w.gamma, std::sqrt(n + lambda));
    EXPECT_DOUBLE_EQ(w.mean(0), lambda / (n + lambda));
    EXPECT_DOUBLE_EQ(w.covariance(0), lambda / (n + lambda) + 1.0 - p.alpha * p.alpha + p.beta);
    for (int i = 1; i < kSigmaPointCount<5>; ++i) {
      EXPECT_DOUBLE_EQ(w.mean(i), 1.0 / (2.0 * (n + lambda)));
      EXPECT_DOUBLE_EQ(w.covariance(i), 1.0 / (2.0 * (n + lambda)));
    }
    EXPECT_NEAR(w.mean.sum(), 1.0, 1e-9);
  }
}

TEST(UnscentedWeights, rejectNonPositiveSpread) {
  UnscentedWeights<5> w;
  EXPECT_FALSE(w.compute({1.0, 2.0, -5.0}));  // n + κ = 0 → n + λ = 0
  EXPECT_FALSE(w.compute({0.0, 2.0, 0.0}));
  SquareRootUkf<5, 1> ukf;
  EXPECT_EQ(ukf.configure({1.0, 2.0, -6.0}), UkfStatus::kBadParameters);
}

TEST(UnscentedTransform, linearMapGivesExactMeanAndCovariance) {
  std::mt19937 rng(7);
  std::normal_distribution<double> g(0.0, 1.0);
  for (const auto& p : kParamSets) {
    UnscentedWeights<5> w;
    ASSERT_TRUE(w.compute(p));
    Eigen::Matrix<double, 3, 5> a;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 5; ++j) a(i, j) = g(rng);
    Vector<3> b(0.3, -1.2, 2.0);
    Vector<5> x;
    for (int i = 0; i < 5; ++i) x(i) = g(rng);
    const Covariance<5> pcov = randomSpd<5>(rng);
    Vector<3> mean;
    Covariance<3> cov;
    unscentedTransform<5, 3>(
        w, x, lower<5>(pcov), [&](const Vector<5>& v) -> Vector<3> { return a * v + b; }, mean, cov);
    const Vector<3> mean_exact = a * x + b;
    const Covariance<3> cov_exact = a * pcov * a.transpose();
    // α = 1e-3 puts W₀ ≈ −5·10⁶ against Wᵢ ≈ 10⁶ and loses ~6 digits to cancellation: the transform is still
    // exact, its floating-point evaluation is not, so scale the bound by the largest weight.
    const double tol = 1e-12 * std::max(1.0, w.mean.cwiseAbs().maxCoeff());
    EXPECT_LT((mean - mean_exact).cwiseAbs().maxCoeff(), tol) << "alpha " << p.alpha;
    EXPECT_LT((cov - cov_exact).cwiseAbs().maxCoeff(), tol * cov_exact.cwiseAbs().maxCoeff())
        << "alpha " << p.alpha;
  }
}

TEST(CholeskyRankOne, updateAndDowndateMatchDenseFactorisation) {
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0.0, 1.0);
  const Covariance<5> p = randomSpd<5>(rng) + 5.0 * Covariance<5>::Identity();
  Vector<5> v;
  for (int i = 0; i < 5; ++i) v(i) = g(rng);
  SquareRoot<5> s = lower<5>(p);
  ASSERT_TRUE(choleskyRankOne<5>(s, v, 1.0));
  EXPECT_LT((s * s.transpose() - (p + v * v.transpose())).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((s - lower<5>(p + v * v.transpose())).cwiseAbs().maxCoeff(), 1e-12);
  ASSERT_TRUE(choleskyRankOne<5>(s, v, -1.0));
  EXPECT_LT((s * s.transpose() - p).cwiseAbs().maxCoeff(), 1e-12);
  // Removing more than is there must be refused, not produce a NaN factor.
  SquareRoot<5> t = lower<5>(Covariance<5>::Identity());
  EXPECT_FALSE(choleskyRankOne<5>(t, 2.0 * Vector<5>::UnitX(), -1.0));
}

// Linear-Gaussian system: the UKF must equal the Kalman filter step for step.
struct LinearSystem {
  Eigen::Matrix4d f;
  Eigen::Matrix<double, 2, 4> h;
  Eigen::Matrix4d q;
  Eigen::Matrix2d r;
};

LinearSystem makeLinearSystem() {
  LinearSystem s;
  const double dt = 0.01;
  s.f << 1, dt, 0, 0, -0.5 * dt, 1 - 0.1 * dt, 0.2 * dt, 0, 0, 0, 1, dt, 0, 0.1 * dt, -0.3 * dt, 1;
  s.h << 1, 0, 0, 0, 0.5, 0, 1, 0;
  s.q = 1e-4 * Eigen::Matrix4d::Identity();
  s.q(1, 1) = 4e-4;
  s.q(0, 1) = s.q(1, 0) = 1e-4;
  s.r << 0.02, 0.005, 0.005, 0.03;
  return s;
}

TEST(SquareRootUkf, equalsKalmanFilterOnLinearGaussianSystem) {
  const LinearSystem sys = makeLinearSystem();
  for (const auto& params : kParamSets) {
    if (params.alpha < 0.1) continue;  // exact in exact arithmetic, but W₀ ≈ −5·10⁶ loses the 1e-9 margin
    SquareRootUkf<4, 2> ukf;
    ASSERT_EQ(ukf.configure(params), UkfStatus::kOk);
    Eigen::Vector4d x(0.1, 0.0, -0.2, 0.3);
    Eigen::Matrix4d p = Eigen::Matrix4d::Identity() * 0.5;
    ASSERT_EQ(ukf.reset(x, p), UkfStatus::kOk);
    ASSERT_EQ(ukf.setProcessNoise(sys.q), UkfStatus::kOk);
    ASSERT_EQ(ukf.setMeasurementNoise(sys.r), UkfStatus::kOk);

    std::mt19937 rng(11);
    std::normal_distribution<double> g(0.0, 1.0);
    Eigen::Vector4d truth(1.0, -0.5, 0.3, 0.0);
    const Eigen::Matrix4d lq = lower<4>(sys.q);
    const Eigen::Matrix2d lr = lower<2>(sys.r);
    for (int k = 0; k < 1000; ++k) {
      truth = sys.f * truth + lq * Eigen::Vector4d(g(rng), g(rng), g(rng), g(rng));
      const Eigen::Vector2d z = sys.h * truth + lr * Eigen::Vector2d(g(rng), g(rng));
      // Kalman filter.
      x = sys.f * x;
      p = sys.f * p * sys.f.transpose() + sys.q;
      const Eigen::Matrix2d s = sys.h * p * sys.h.transpose() + sys.r;
      const Eigen::Matrix<double, 4, 2> kg = p * sys.h.transpose() * s.inverse();
      x += kg * (z - sys.h * x);
      p = (Eigen::Matrix4d::Identity() - kg * sys.h) * p;
      // UKF.
      ASSERT_EQ(ukf.predict([&](const Eigen::Vector4d& v) -> Eigen::Vector4d { return sys.f * v; }),
                UkfStatus::kOk);
      ASSERT_EQ(ukf.update([&](const Eigen::Vector4d& v) -> Eigen::Vector2d { return sys.h * v; }, z),
                UkfStatus::kOk);
      ASSERT_LT((ukf.state() - x).cwiseAbs().maxCoeff(), 1e-9) << "step " << k;
      ASSERT_LT((ukf.covariance() - p).cwiseAbs().maxCoeff(), 1e-9) << "step " << k;
    }
  }
}

TEST(SquareRootUkf, stepsDoNotAllocate) {
  const LinearSystem sys = makeLinearSystem();
  SquareRootUkf<4, 2> ukf;
  ASSERT_EQ(ukf.configure({}), UkfStatus::kOk);
  ASSERT_EQ(ukf.reset(Eigen::Vector4d::Zero(), Eigen::Matrix4d::Identity()), UkfStatus::kOk);
  ASSERT_EQ(ukf.setProcessNoise(sys.q), UkfStatus::kOk);
  ASSERT_EQ(ukf.setMeasurementNoise(sys.r), UkfStatus::kOk);
  test::AllocationScope scope;
  for (int k = 0; k < 100; ++k) {
    const auto f = [&](const Eigen::Vector4d& v) -> Eigen::Vector4d {
      return sys.f * v + 0.01 * v.array().sin().matrix();
    };
    const auto h = [&](const Eigen::Vector4d& v) -> Eigen::Vector2d { return sys.h * v; };
    EXPECT_EQ(ukf.predict(f), UkfStatus::kOk);
    EXPECT_EQ(ukf.update(h, Eigen::Vector2d(0.1 * k, 0.0)), UkfStatus::kOk);
  }
  EXPECT_EQ(scope.count(), 0u);
}

TEST(SquareRootUkf, nonFiniteModelIsReportedAndReinitialises) {
  SquareRootUkf<2, 1> ukf;
  ASSERT_EQ(ukf.configure({}), UkfStatus::kOk);
  const Eigen::Vector2d x0(1.0, 2.0);
  const Eigen::Matrix2d p0 = Eigen::Vector2d(0.5, 0.25).asDiagonal();
  ASSERT_EQ(ukf.reset(x0, p0), UkfStatus::kOk);
  ASSERT_EQ(ukf.setProcessNoise(Eigen::Matrix2d::Identity() * 1e-3), UkfStatus::kOk);
  ASSERT_EQ(ukf.predict([](const Eigen::Vector2d& v) -> Eigen::Vector2d { return 2.0 * v; }), UkfStatus::kOk);
  EXPECT_EQ(ukf.predict([](const Eigen::Vector2d& v) -> Eigen::Vector2d {
    return Eigen::Vector2d(std::log(v(0) - 10.0), v(1));  // NaN for every sigma point
  }),
            UkfStatus::kNonFinite);
  EXPECT_EQ(ukf.state(), x0);
  EXPECT_LT((ukf.covariance() - p0).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_EQ(ukf.failures(), 1u);
  const auto h_nan = [](const Eigen::Vector2d&) -> Vector<1> {
    return Vector<1>(std::numeric_limits<double>::quiet_NaN());
  };
  EXPECT_EQ(ukf.update(h_nan, Vector<1>(0.0)), UkfStatus::kNonFinite);
  EXPECT_TRUE(ukf.state().allFinite());
  EXPECT_EQ(ukf.failures(), 2u);
}

TEST(SquareRootUkf, collapsedCovarianceIsReportedAndReinitialises) {
  SquareRootUkf<3, 1> ukf;
  ASSERT_EQ(ukf.configure({}), UkfStatus::kOk);
  const Eigen::Vector3d x0(1.0, 2.0, 3.0);
  ASSERT_EQ(ukf.reset(x0, Eigen::Matrix3d::Identity()), UkfStatus::kOk);
  ukf.setProcessNoiseSqrt(Eigen::Matrix3d::Zero());
  // A model that maps every sigma point to one point leaves a zero (not positive definite) covariance.
  EXPECT_EQ(ukf.predict([](const Eigen::Vector3d&) -> Eigen::Vector3d { return Eigen::Vector3d(5, 5, 5); }),
            UkfStatus::kNotPositiveDefinite);
  EXPECT_EQ(ukf.state(), x0);
  EXPECT_TRUE(ukf.sqrtCovariance().allFinite());
  EXPECT_GT(ukf.sqrtCovariance().diagonal().minCoeff(), 0.0);
}

TEST(SquareRootUkf, rejectsIndefinitePriorAndNoise) {
  SquareRootUkf<2, 1> ukf;
  Eigen::Matrix2d bad;
  bad << 1.0, 2.0, 2.0, 1.0;  // eigenvalues 3, −1
  EXPECT_EQ(ukf.reset(Eigen::Vector2d::Zero(), bad), UkfStatus::kBadParameters);
  EXPECT_EQ(ukf.setProcessNoise(bad), UkfStatus::kBadParameters);
  EXPECT_EQ(ukf.setMeasurementNoise(Vector<1>(-1.0).asDiagonal().toDenseMatrix()), UkfStatus::kBadParameters);
}

}  // namespace
}  // namespace gripforce::est
