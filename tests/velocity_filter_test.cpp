// SPDX-License-Identifier: MIT
#include "estimators/velocity_filter.hpp"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>
#include <random>

#include "support/alloc_counter.hpp"

using gripforce::est::VelocityFilter;
using gripforce::est::VelocityFilterConfig;

TEST(VelocityFilter, tracksConstantVelocityRamp) {
  VelocityFilter filter;
  const double v_rad_s = 0.57;  // the seed's maximum jaw speed
  for (int k = 0; k < 2000; ++k) filter.update(0.1 + v_rad_s * k * 1e-3);
  EXPECT_NEAR(filter.velocity_rad_s(), v_rad_s, 1e-6);
  EXPECT_NEAR(filter.position_rad(), 0.1 + v_rad_s * 1999e-3, 1e-9);
}

TEST(VelocityFilter, firstSampleInitialisesPositionWithZeroVelocity) {
  VelocityFilter filter;
  EXPECT_FALSE(filter.initialised());
  EXPECT_EQ(filter.update(1.25), 0.0);
  EXPECT_TRUE(filter.initialised());
  EXPECT_EQ(filter.position_rad(), 1.25);
  filter.reset();
  EXPECT_FALSE(filter.initialised());
}

TEST(VelocityFilter, followsSineWithSmallLagAndNoiseRejection) {
  // 0.5 Hz sine of 1 rad amplitude, encoder noise 2e-4 rad: the velocity error stays well below the
  // amplitude.
  VelocityFilter filter;
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 2e-4);
  const double w = 2.0 * M_PI * 0.5;
  double worst = 0.0;
  for (int k = 0; k < 10000; ++k) {
    const double t = k * 1e-3;
    const double v = filter.update(std::sin(w * t) + noise(rng));
    if (k > 500) worst = std::max(worst, std::abs(v - w * std::cos(w * t)));
  }
  EXPECT_LT(worst,
            0.1 * w);  // measured 0.056 w: noise-limited, plus the CV model lag at peak acceleration w²
  EXPECT_GT(worst, 0.0);
}

TEST(VelocityFilter, covarianceStaysSymmetricPositiveDefinite) {
  VelocityFilter filter;
  for (int k = 0; k < 100000; ++k) filter.update(std::sin(k * 1e-3));
  const auto& p = filter.covariance();
  EXPECT_NEAR(p(0, 1), p(1, 0), 1e-18);
  EXPECT_GT(p(0, 0), 0.0);
  EXPECT_GT(p.determinant(), 0.0);
}

TEST(VelocityFilter, updateDoesNotAllocate) {
  VelocityFilter filter(VelocityFilterConfig{});
  gripforce::test::AllocationScope scope;
  for (int k = 0; k < 1000; ++k) filter.update(k * 1e-4);
  EXPECT_EQ(scope.count(), 0u);
}

// A lost sample is a prediction, not a one-period jump: on a ramp with every 10th sample lost (the position
// moving on meanwhile) the velocity stays on the ramp's; taking each gap as one period would read it 2× high.
TEST(VelocityFilter, gapsArePredictedOverNotTakenAsOnePeriod) {
  VelocityFilter filter;
  const double v_rad_s = 0.5;
  double worst = 0.0;
  for (int k = 0; k < 3000; ++k) {
    if (k % 10 == 5) {
      filter.predictOnly(filter.stepsIn(1e-3));  // this cycle never arrived
      continue;
    }
    filter.update(v_rad_s * k * 1e-3);
    if (k > 500) worst = std::max(worst, std::abs(filter.velocity_rad_s() - v_rad_s));
  }
  EXPECT_LT(worst, 1e-6);
  // The same gap given as the next sample's dt instead: two periods in one update.
  VelocityFilter by_dt;
  for (int k = 0; k < 3000; ++k) {
    if (k % 10 == 5) continue;
    by_dt.update(v_rad_s * k * 1e-3, by_dt.stepsIn(k % 10 == 6 ? 2e-3 : 1e-3));
  }
  EXPECT_NEAR(by_dt.velocity_rad_s(), v_rad_s, 1e-6);
  EXPECT_NEAR(by_dt.velocity_rad_s(), filter.velocity_rad_s(), 1e-12);
}

TEST(VelocityFilter, stepsInRoundsAndBoundsTheGap) {
  VelocityFilter filter;
  EXPECT_EQ(filter.stepsIn(1e-3), 1);
  EXPECT_EQ(filter.stepsIn(1.4e-3), 1);
  EXPECT_EQ(filter.stepsIn(2.6e-3), 3);
  EXPECT_EQ(filter.stepsIn(0.0), 1);
  EXPECT_EQ(filter.stepsIn(std::nan("")), 1);
  EXPECT_EQ(filter.stepsIn(10.0), VelocityFilter::kMaxGapSteps + 1);
}

TEST(VelocityFilter, gapLongerThanTheLimitRestarts) {
  VelocityFilter filter;
  for (int k = 0; k < 100; ++k) filter.update(0.3 * k * 1e-3);
  filter.update(5.0, VelocityFilter::kMaxGapSteps + 1);
  EXPECT_EQ(filter.velocity_rad_s(), 0.0);  // restarted: position taken, velocity unknown
  EXPECT_EQ(filter.position_rad(), 5.0);
}
