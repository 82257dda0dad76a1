// SPDX-License-Identifier: MIT
#include "daemon/loop_stats.hpp"

#include <gtest/gtest.h>

#include <array>
#include <atomic>
#include <bit>
#include <thread>

#include "support/alloc_counter.hpp"

using gripforce::daemon::LatencyHistogram;
using gripforce::daemon::LoopSnapshot;
using gripforce::daemon::LoopStatus;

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

namespace {
constexpr std::size_t kWords = sizeof(LoopSnapshot) / sizeof(std::uint64_t);
using Words = std::array<std::uint64_t, kWords>;
// Every field distinct: v, v + 1, ... in declaration order.
LoopSnapshot allFields(std::uint64_t v) {
  Words w{};
  for (std::size_t i = 0; i < kWords; ++i) w[i] = v + i;
  return std::bit_cast<LoopSnapshot>(w);
}
bool consistent(const LoopSnapshot& s) {
  const auto w = std::bit_cast<Words>(s);
  for (std::size_t i = 0; i < kWords; ++i) {
    if (w[i] != w[0] + i) return false;
  }
  return true;
}
}  // namespace

TEST(LoopStatus, readBeforeTheFirstPublishIsAllZero) {
  const LoopStatus status;
  const LoopSnapshot s = status.read();
  EXPECT_EQ(s.cycles, 0u);
  EXPECT_EQ(s.wakeups, 0u);
  EXPECT_EQ(status.publishes(), 0u);
}

TEST(LoopStatus, readReturnsTheLastPublishedSnapshot) {
  LoopStatus status;
  LoopSnapshot s;
  s.cycles = 7;
  s.resyncs = 3;
  s.wakeups = 11;
  status.publish(s);
  const LoopSnapshot r = status.read();
  EXPECT_EQ(r.cycles, 7u);
  EXPECT_EQ(r.resyncs, 3u);
  EXPECT_EQ(r.wakeups, 11u);
  EXPECT_EQ(status.publishes(), 1u);
}

TEST(LoopStatus, readerNeverSeesAMixOfTwoPublishes) {
  LoopStatus status;
  status.publish(allFields(0));
  std::atomic<bool> done{false};
  std::thread writer([&] {
    for (std::uint64_t k = 1; k <= 200'000; ++k) status.publish(allFields(k * 100));
    done.store(true);
  });
  std::uint64_t reads = 0, torn = 0, last = 0, backwards = 0;
  while (!done.load()) {
    const LoopSnapshot s = status.read();
    ++reads;
    if (!consistent(s)) ++torn;
    const std::uint64_t first = s.cycles;  // the first field
    if (first < last) ++backwards;
    last = first;
  }
  writer.join();
  EXPECT_GT(reads, 0u);
  EXPECT_EQ(torn, 0u) << "a read mixed two publishes";
  EXPECT_EQ(backwards, 0u) << "a read went back in time";
  EXPECT_EQ(status.read().cycles, 200'000u * 100);
}

TEST(LoopStatus, publishDoesNotAllocate) {
  LoopStatus status;
  gripforce::test::AllocationScope scope;
  for (std::uint64_t k = 0; k < 10'000; ++k) status.publish(allFields(k));
  EXPECT_EQ(scope.count(), 0u);
}
