// SPDX-License-Identifier: MIT
#include "daemon/loop_stats.hpp"

#include <gtest/gtest.h>

#include "support/alloc_counter.hpp"

using gripforce::daemon::LatencyHistogram;

TEST(LatencyHistogram, summaryOfKnownSamples) {
  LatencyHistogram h(1000);
  for (int i = 1; i <= 1000; ++i) h.record(i % 1000);  // 0..999 once each
  const auto s = h.summary();
  EXPECT_EQ(s.count, 1000u);
  EXPECT_EQ(s.min_us, 0);
  EXPECT_EQ(s.max_us, 999);
  EXPECT_NEAR(s.avg_us, 499.5, 1e-9);
  EXPECT_EQ(s.p50_us, 499);
  EXPECT_EQ(s.p99_us, 989);
  EXPECT_EQ(s.p999_us, 998);
  EXPECT_EQ(s.overflows, 0u);
}

TEST(LatencyHistogram, samplesAboveRangeOverflowAndReportMax) {
  LatencyHistogram h(100);
  for (int i = 0; i < 98; ++i) h.record(10);
  h.record(5000);
  h.record(7000);
  const auto s = h.summary();
  EXPECT_EQ(s.overflows, 2u);
  EXPECT_EQ(s.max_us, 7000);
  EXPECT_EQ(s.p50_us, 10);
  EXPECT_EQ(s.p99_us, 7000);  // the 99th sample is in the overflow bucket: report the max
}

TEST(LatencyHistogram, negativeSampleCountsAsZero) {
  LatencyHistogram h(10);
  h.record(-5);
  EXPECT_EQ(h.summary().min_us, 0);
  EXPECT_EQ(h.bucket(0), 1u);
}

TEST(LatencyHistogram, emptySummaryIsZero) {
  LatencyHistogram h(10);
  EXPECT_EQ(h.summary().count, 0u);
}

TEST(LatencyHistogram, recordDoesNotAllocate) {
  LatencyHistogram h(10000);
  gripforce::test::AllocationScope scope;
  for (int i = 0; i < 100000; ++i) h.record(i % 20000);
  EXPECT_EQ(scope.count(), 0u);
}
