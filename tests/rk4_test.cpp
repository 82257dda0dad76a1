// SPDX-License-Identifier: MIT
#include "estimators/rk4.hpp"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cmath>

#include "support/alloc_counter.hpp"

namespace gripforce::est {
namespace {

// Damped, forced oscillator ẍ + 2ζω ẋ + ω² x = cos(t) has a closed-form solution; a time-dependent forcing
// term exercises the t + h/2 and t + h stages, which an autonomous test problem would not.
struct Oscillator {
  static constexpr double kOmega = 3.0;
  static constexpr double kZeta = 0.1;
  Eigen::Vector2d operator()(double t, const Eigen::Vector2d& x) const {
    return {x(1), std::cos(t) - 2.0 * kZeta * kOmega * x(1) - kOmega * kOmega * x(0)};
  }
};

// Exact solution for x(0) = 0, ẋ(0) = 0: particular + homogeneous parts.
Eigen::Vector2d exactOscillator(double t) {
  const double w = Oscillator::kOmega;
  const double z = Oscillator::kZeta;
  // Particular solution A cos t + B sin t.
  const double den = (w * w - 1.0) * (w * w - 1.0) + 4.0 * z * z * w * w;
  const double a = (w * w - 1.0) / den;
  const double b = 2.0 * z * w / den;
  const double wd = w * std::sqrt(1.0 - z * z);
  const double s = z * w;
  // Homogeneous e^{−st}(C cos wd t + D sin wd t) with C = −A, D = (s C − B) / wd... from x(0)=0, ẋ(0)=0.
  const double c = -a;
  const double d = (s * c - b) / wd;
  const double e = std::exp(-s * t);
  const double x = a * std::cos(t) + b * std::sin(t) + e * (c * std::cos(wd * t) + d * std::sin(wd * t));
  const double v = -a * std::sin(t) + b * std::cos(t) -
                   s * e * (c * std::cos(wd * t) + d * std::sin(wd * t)) +
                   e * wd * (-c * std::sin(wd * t) + d * std::cos(wd * t));
  return {x, v};
}

double globalError(int steps) {
  const double t_end = 5.0;
  const Eigen::Vector2d x =
      rk4Integrate<Eigen::Vector2d>(Oscillator{}, 0.0, Eigen::Vector2d::Zero(), t_end, steps);
  return (x - exactOscillator(t_end)).norm();
}

TEST(Rk4, exactSolutionOfTheTestProblemSatisfiesTheOde) {
  // Guard the reference itself: its derivative by central differences equals the ODE right-hand side.
  for (double t : {0.0, 0.7, 2.3, 4.9}) {
    const double h = 1e-5;
    const Eigen::Vector2d fd = (exactOscillator(t + h) - exactOscillator(t - h)) / (2.0 * h);
    EXPECT_LT((fd - Oscillator{}(t, exactOscillator(t))).norm(), 1e-6) << t;
  }
  EXPECT_LT(exactOscillator(0.0).norm(), 1e-15);
}

TEST(Rk4, convergesAtFourthOrder) {
  double previous = globalError(50);
  for (int steps : {100, 200, 400}) {
    const double error = globalError(steps);
    const double order = std::log2(previous / error);
    EXPECT_NEAR(order, 4.0, 0.15) << steps << " steps, error " << error;
    previous = error;
  }
  EXPECT_LT(globalError(400), 5e-8);  // 2.0e-8 measured
}

TEST(Rk4, scalarExponentialDecayMatchesTaylorPolynomial) {
  // For ẋ = λx one RK4 step multiplies by the degree-4 Taylor polynomial of e^{λh}, exactly.
  const double lambda = -2.5;
  const double h = 0.3;
  const double z = lambda * h;
  const double expected = 1.0 + z + z * z / 2.0 + z * z * z / 6.0 + z * z * z * z / 24.0;
  EXPECT_NEAR(rk4Step<double>([&](double, double x) { return lambda * x; }, 0.0, 1.0, h), expected, 1e-15);
}

TEST(Rk4, integrationDoesNotAllocate) {
  test::AllocationScope scope;
  const Eigen::Vector2d x =
      rk4Integrate<Eigen::Vector2d>(Oscillator{}, 0.0, Eigen::Vector2d(1.0, 0.0), 1.0, 100);
  EXPECT_EQ(scope.count(), 0u);
  EXPECT_TRUE(x.allFinite());
}

}  // namespace
}  // namespace gripforce::est
