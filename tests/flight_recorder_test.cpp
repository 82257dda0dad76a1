// SPDX-License-Identifier: MIT
#include "daemon/flight_recorder.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <fstream>
#include <string>
#include <thread>

#include "drivers/candump_log.hpp"
#include "support/alloc_counter.hpp"

using gripforce::daemon::FlightRecorder;
using gripforce::drv::CanFrame;

namespace {
CanFrame numbered(std::uint32_t i) {
  CanFrame f;
  f.id = 0x110 + (i % 4);
  f.len = 8;
  f.data[0] = static_cast<std::uint8_t>(i);
  f.data[1] = static_cast<std::uint8_t>(i >> 8);
  f.data[2] = static_cast<std::uint8_t>(i >> 16);
  f.time_us = 1'700'000'000'000'000LL + i * 250;
  return f;
}
std::uint32_t numberOf(const CanFrame& f) { return f.data[0] | (f.data[1] << 8) | (f.data[2] << 16); }
}  // namespace

TEST(FlightRecorder, keepsTheLastCapacityFramesOldestFirst) {
  FlightRecorder r(100);
  for (std::uint32_t i = 0; i < 1234; ++i) r.push(numbered(i));
  const auto frames = r.snapshot();
  ASSERT_EQ(frames.size(), 100u);
  for (std::size_t k = 0; k < frames.size(); ++k) EXPECT_EQ(numberOf(frames[k]), 1134 + k);
}

TEST(FlightRecorder, partialRingHoldsEverythingPushed) {
  FlightRecorder r(100);
  for (std::uint32_t i = 0; i < 7; ++i) r.push(numbered(i));
  EXPECT_EQ(r.snapshot().size(), 7u);
}

TEST(FlightRecorder, zeroCapacityRecordsNothing) {
  FlightRecorder r(0);
  r.push(numbered(1));
  EXPECT_TRUE(r.snapshot().empty());
}

TEST(FlightRecorder, pushDoesNotAllocate) {
  FlightRecorder r(1000);
  gripforce::test::AllocationScope scope;
  for (std::uint32_t i = 0; i < 10000; ++i) r.push(numbered(i));
  EXPECT_EQ(scope.count(), 0u);
}

TEST(FlightRecorder, snapshotWhileWritingIsNeverTorn) {
  FlightRecorder r(64);
  std::atomic<bool> stop{false};
  std::thread writer([&] {
    for (std::uint32_t i = 0; !stop.load(); ++i) r.push(numbered(i & 0xFFFFFF));
  });
  for (int k = 0; k < 200; ++k) {
    const auto frames = r.snapshot();
    for (std::size_t i = 1; i < frames.size(); ++i) {
      // Every frame kept is whole (its ID matches its number) and in push order.
      ASSERT_EQ(frames[i].id, 0x110 + numberOf(frames[i]) % 4);
      ASSERT_GT(numberOf(frames[i]), numberOf(frames[i - 1]));
    }
  }
  stop = true;
  writer.join();
}

TEST(FlightRecorder, dumpWritesAReplayableCandumpLog) {
  FlightRecorder r(10);
  for (std::uint32_t i = 0; i < 15; ++i) r.push(numbered(i));
  const std::string path = testing::TempDir() + "/recorder_" + std::to_string(::getpid()) + ".log";
  std::string error;
  ASSERT_EQ(r.dump(path, "vcan0", error), 10) << error;
  const auto records = gripforce::drv::readCandumpLog(path);
  ASSERT_EQ(records.size(), 10u);
  EXPECT_EQ(numberOf(records[0].frame), 5u);
  EXPECT_EQ(records[0].frame.time_us, numbered(5).time_us);
  EXPECT_EQ(records[9].ifaceName(), "vcan0");
  std::remove(path.c_str());
}

TEST(FlightRecorder, dumpToAnUnwritablePathReportsWhy) {
  FlightRecorder r(10);
  r.push(numbered(1));
  std::string error;
  EXPECT_EQ(r.dump("/nonexistent-dir/x.log", "vcan0", error), -1);
  EXPECT_FALSE(error.empty());
}
