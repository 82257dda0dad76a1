// SPDX-License-Identifier: MIT
#include "daemon/flight_recorder.hpp"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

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

namespace {
using gripforce::daemon::RecorderDumps;
using Kind = RecorderDumps::Result::Kind;

// A fresh directory for dumps, removed with its contents.
struct DumpDir {
  std::filesystem::path path;
  explicit DumpDir(const char* tag)
      : path(std::filesystem::path(testing::TempDir()) /
             (std::string("recorder_") + tag + "_" + std::to_string(::getpid()))) {
    std::filesystem::remove_all(path);
  }
  ~DumpDir() { std::filesystem::remove_all(path); }
  [[nodiscard]] std::vector<std::string> names() const {
    std::vector<std::string> out;
    if (!std::filesystem::exists(path)) return out;
    for (const auto& e : std::filesystem::directory_iterator(path)) out.push_back(e.path().filename());
    std::sort(out.begin(), out.end());
    return out;
  }
};

gripforce::daemon::RecorderConfig dumpConfig(const DumpDir& dir) {
  gripforce::daemon::RecorderConfig c;
  c.directory = dir.path;
  c.min_interval_s = 0;
  c.max_files = 100;
  c.max_total_mib = 100;
  return c;
}

constexpr std::int64_t kSecond = 1'000'000'000;
const timespec kNoon{1'800'000'000, 123'456'789};  // 2027-01-15T08:00:00.123456789Z

std::unique_ptr<FlightRecorder> filled(std::size_t capacity, std::uint32_t pushes) {
  auto r = std::make_unique<FlightRecorder>(capacity);
  for (std::uint32_t i = 0; i < pushes; ++i) r->push(numbered(i));
  return r;
}
}  // namespace

TEST(RecorderDumps, writesAReplayableCandumpLogOfTheRingMode0600) {
  DumpDir dir("log");
  const auto r = filled(10, 15);
  RecorderDumps dumps(dumpConfig(dir));
  const auto res = dumps.write(*r, "vcan0", "requested", kNoon, kSecond);
  ASSERT_EQ(res.kind, Kind::kWritten) << res.error;
  EXPECT_EQ(res.frames, 10);
  EXPECT_EQ(res.path, dir.path.string() + "/gripforced-20270115T080000.123456789Z-000-requested.log");
  const auto records = gripforce::drv::readCandumpLog(res.path);
  ASSERT_EQ(records.size(), 10u);
  EXPECT_EQ(numberOf(records[0].frame), 5u);
  EXPECT_EQ(records[0].frame.time_us, numbered(5).time_us);
  EXPECT_EQ(records[9].ifaceName(), "vcan0");
  struct stat st {};
  ASSERT_EQ(::stat(res.path.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  ASSERT_EQ(::stat(dir.path.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0700u) << "the directory it created";
}

TEST(RecorderDumps, twoDumpsWithTheSameTimestampAreBothKept) {
  DumpDir dir("same");
  RecorderDumps dumps(dumpConfig(dir));
  const auto a = dumps.write(*filled(10, 3), "vcan0", "bus-off", kNoon, kSecond);
  const auto b = dumps.write(*filled(10, 7), "vcan0", "bus-off", kNoon, 2 * kSecond);
  ASSERT_EQ(a.kind, Kind::kWritten) << a.error;
  ASSERT_EQ(b.kind, Kind::kWritten) << b.error;
  EXPECT_NE(a.path, b.path);
  EXPECT_EQ(gripforce::drv::readCandumpLog(a.path).size(), 3u);
  EXPECT_EQ(gripforce::drv::readCandumpLog(b.path).size(), 7u);
}

TEST(RecorderDumps, plantedSymlinkAtTheNextNameIsNotFollowed) {
  DumpDir dir("symlink");
  std::filesystem::create_directories(dir.path);
  // The victim: a file the daemon (root, say) could write. The attacker links the predictable name to it.
  const std::filesystem::path victim = dir.path.string() + "-victim";
  std::ofstream(victim) << "precious\n";
  const std::string name = RecorderDumps::fileName(kNoon, 0, "bus-off");
  std::filesystem::create_symlink(victim, dir.path / name);
  RecorderDumps dumps(dumpConfig(dir));
  const auto res = dumps.write(*filled(10, 5), "vcan0", "bus-off", kNoon, kSecond);
  ASSERT_EQ(res.kind, Kind::kWritten) << res.error;
  EXPECT_NE(res.path, (dir.path / name).string()) << "wrote through the planted link";
  std::ifstream in(victim);
  const std::string text((std::istreambuf_iterator<char>(in)), {});
  EXPECT_EQ(text, "precious\n");
  EXPECT_TRUE(std::filesystem::is_symlink(dir.path / name)) << "retention must not delete what is not ours";
  std::filesystem::remove(victim);
}

TEST(RecorderDumps, symlinkedDirectoryIsRefused) {
  DumpDir dir("linkdir");
  DumpDir real("linkdir_target");
  std::filesystem::create_directories(real.path);
  std::filesystem::create_directory_symlink(real.path, dir.path);
  RecorderDumps dumps(dumpConfig(dir));
  const auto res = dumps.write(*filled(10, 5), "vcan0", "requested", kNoon, kSecond);
  EXPECT_EQ(res.kind, Kind::kFailed);
  EXPECT_NE(res.error.find("is a symlink, which is not followed"), std::string::npos) << res.error;
  EXPECT_TRUE(real.names().empty());
  std::filesystem::remove(dir.path);
}

TEST(RecorderDumps, dumpsSoonerThanTheMinimumIntervalAreSkippedAndCounted) {
  DumpDir dir("rate");
  auto c = dumpConfig(dir);
  c.min_interval_s = 10;
  RecorderDumps dumps(c);
  const auto r = filled(10, 5);
  timespec t = kNoon;
  EXPECT_EQ(dumps.write(*r, "vcan0", "bus-off", t, 100 * kSecond).kind, Kind::kWritten);
  for (int i = 1; i <= 9; ++i) {  // one a second, as a flood of fake bus-off frames would ask
    t.tv_sec += 1;
    const auto res = dumps.write(*r, "vcan0", "bus-off", t, (100 + i) * kSecond);
    EXPECT_EQ(res.kind, Kind::kRateLimited);
    EXPECT_EQ(res.skipped, static_cast<std::uint64_t>(i));
  }
  t.tv_sec += 1;
  const auto later = dumps.write(*r, "vcan0", "bus-off", t, 110 * kSecond);
  EXPECT_EQ(later.kind, Kind::kWritten);
  EXPECT_EQ(later.skipped, 9u);
  EXPECT_EQ(dir.names().size(), 2u);
}

TEST(RecorderDumps, retentionDeletesOurOldestDumpsBeyondMaxFilesOnly) {
  DumpDir dir("files");
  auto c = dumpConfig(dir);
  c.max_files = 3;
  std::filesystem::create_directories(dir.path);
  std::ofstream(dir.path / "notes.txt") << "not a dump\n";
  RecorderDumps dumps(c);
  const auto r = filled(10, 5);
  std::vector<std::string> written;
  timespec t = kNoon;
  for (int i = 0; i < 5; ++i, t.tv_sec += 60) {
    const auto res = dumps.write(*r, "vcan0", "overruns", t, (i + 1) * kSecond);
    ASSERT_EQ(res.kind, Kind::kWritten) << res.error;
    EXPECT_EQ(res.deleted, i < 3 ? 0u : 1u);
    written.push_back(std::filesystem::path(res.path).filename());
  }
  const std::vector<std::string> want{written[2], written[3], written[4], "notes.txt"};
  EXPECT_EQ(dir.names(), want);
}

TEST(RecorderDumps, retentionKeepsTheTotalSizeUnderItsCapButAlwaysTheNewest) {
  DumpDir dir("size");
  auto c = dumpConfig(dir);
  c.max_total_mib = 1;
  RecorderDumps dumps(c);
  // 40,000 frames ≈ 2 MiB of candump text: each dump alone is over the cap.
  const auto r = filled(40'000, 40'000);
  timespec t = kNoon;
  std::string last;
  for (int i = 0; i < 3; ++i, t.tv_sec += 60) {
    const auto res = dumps.write(*r, "vcan0", "overruns", t, (i + 1) * kSecond);
    ASSERT_EQ(res.kind, Kind::kWritten) << res.error;
    last = std::filesystem::path(res.path).filename();
  }
  EXPECT_EQ(dir.names(), std::vector<std::string>{last});
}

TEST(RecorderDumps, unwritableDirectoryReportsWhy) {
  const auto r = filled(10, 1);
  gripforce::daemon::RecorderConfig c;
  c.directory = "/nonexistent-dir/sub";
  RecorderDumps dumps(c);
  const auto res = dumps.write(*r, "vcan0", "requested", kNoon, kSecond);
  EXPECT_EQ(res.kind, Kind::kFailed);
  EXPECT_NE(res.error.find("/nonexistent-dir/sub"), std::string::npos) << res.error;
}
