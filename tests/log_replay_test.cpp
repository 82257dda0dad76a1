// SPDX-License-Identifier: MIT
// A simulated recording replayed onto a real vcan interface with `canplayer -I` is captured unchanged by
// `candump -l` (run inside tools/with-vcan). Pacing: the log's 1 ms cycles are stretched ×4 so the bus
// carries 1,250 frames/s, the rate at which DEVELOPERS.md's UML trial lost no frame with candump capturing;
// the capture is filtered to the protocol IDs and candump -d reports any socket drop, so the test demands
// every frame.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>
#include "support/temp_dir.hpp"

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "drivers/candump_log.hpp"
#include "tools/sim/recording_writer.hpp"
#include "tools/sim/simulator.hpp"

namespace sim = gripforce::cli::sim;
namespace drv = gripforce::drv;
namespace fs = std::filesystem;

namespace {

constexpr int kStretch = 4;           ///< 1 ms cycles → 4 ms: 5 frames / 4 ms = 1,250 frames/s
constexpr double kDurationS = 0.5;    ///< simulated time: 500 cycles, 2,500 frames, 2 s on the bus
constexpr int kIdleExitMs = 4000;     ///< candump -T: exit after this long without a frame [ms]
constexpr canid_t kMarkerId = 0x7FF;  ///< start/end markers, outside the protocol map

using gripforce::test::TempDir;

bool sameFrame(const drv::CanFrame& a, const drv::CanFrame& b) {
  if (a.id != b.id || a.len != b.len || a.is_fd != b.is_fd) return false;
  for (std::size_t i = 0; i < a.len; ++i) {
    if (a.data[i] != b.data[i]) return false;
  }
  return true;
}

}  // namespace

TEST(LogReplay, candumpSeesEveryFrameCanplayerReplaysFromASimulatedLog) {
  ASSERT_EQ(std::system("ip link show vcan0 >/dev/null 2>&1"), 0)
      << "vcan0 missing: run through tools/with-vcan";
  TempDir dir;
  // 1. A short simulated grasp recording, then the same frames with stretched timestamps.
  sim::SimConfig config;
  config.duration_s = kDurationS;
  config.seed = 9;
  sim::RecordingStats stats;
  std::string error;
  ASSERT_TRUE(sim::writeRecording(config, {dir.file("sim.log"), "vcan0"}, stats, error)) << error;
  const std::vector<drv::CandumpRecord> sent = drv::readCandumpLog(dir.file("sim.log"));
  ASSERT_EQ(sent.size(), stats.frames);
  {
    drv::CandumpWriter paced;
    ASSERT_TRUE(paced.open(dir.file("paced.log"))) << paced.error();
    const std::int64_t t0 = sent.front().frame.time_us;
    for (drv::CandumpRecord r : sent) {
      r.frame.time_us = t0 + (r.frame.time_us - t0) * kStretch;
      ASSERT_TRUE(paced.write(r.frame, "vcan0"));
    }
    ASSERT_TRUE(paced.close());
  }

  // 2. candump -l in its own directory (it names its file candump-<date>.log), filtered, reporting drops.
  const std::string capture_dir = dir.file("capture");
  fs::create_directory(capture_dir);
  const pid_t dump = ::fork();
  ASSERT_GE(dump, 0);
  if (dump == 0) {
    if (::chdir(capture_dir.c_str()) != 0) ::_exit(126);
    const std::string timeout = std::to_string(kIdleExitMs);
    // -r: an 8 MiB receive queue, so candump descheduled for a while in a busy guest still loses nothing.
    ::execlp("candump", "candump", "-l", "-d", "-r", "8388608", "-T", timeout.c_str(),
             "vcan0,110:7FC,300:7FF,7FF:7FF", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  // A guest schedules slowly: give candump time to bind, then mark the start; the marker proves it listened.
  std::this_thread::sleep_for(std::chrono::seconds(2));
  EXPECT_EQ(std::system("cansend vcan0 7FF#01"), 0);
  const auto start = std::chrono::steady_clock::now();
  const int play = std::system(("canplayer -I " + dir.file("paced.log")).c_str());
  const double play_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(std::system("cansend vcan0 7FF#02"), 0);
  EXPECT_EQ(play, 0) << "canplayer failed";

  // 3. candump exits kIdleExitMs after the end marker; never wait forever.
  int status = 0;
  bool exited = false;
  for (int i = 0; i < 300 && !exited; ++i) {
    exited = ::waitpid(dump, &status, WNOHANG) == dump;
    if (!exited) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  if (!exited) {
    ::kill(dump, SIGTERM);
    ::waitpid(dump, &status, 0);
  }
  ASSERT_TRUE(exited) << "candump did not exit after " << kIdleExitMs << " ms idle";

  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(capture_dir)) files.push_back(e.path().string());
  ASSERT_EQ(files.size(), 1u) << "candump -l must write exactly one log";
  drv::CandumpReader reader;
  ASSERT_TRUE(reader.open(files[0])) << reader.error();
  std::vector<drv::CandumpRecord> seen;
  bool start_marker = false, end_marker = false;
  drv::CandumpRecord r;
  while (reader.next(r)) {
    if (r.frame.id == kMarkerId) {
      (r.frame.data[0] == 1 ? start_marker : end_marker) = true;
      continue;
    }
    if (start_marker && !end_marker) seen.push_back(r);
  }
  ASSERT_FALSE(reader.failed()) << reader.error();
  ASSERT_TRUE(start_marker) << "candump was not listening when the replay started";
  ASSERT_TRUE(end_marker) << "candump missed the end marker";
  EXPECT_EQ(reader.droppedFrames(), 0u) << "candump reported socket drops";

  // 4. The same frames, in the same order, paced as logged.
  ASSERT_EQ(seen.size(), sent.size())
      << "frames lost or added at 1,250 frames/s (canplayer took " << play_s << " s)";
  for (std::size_t i = 0; i < sent.size(); ++i) {
    ASSERT_TRUE(sameFrame(seen[i].frame, sent[i].frame)) << "frame " << i << " differs";
    ASSERT_EQ(seen[i].ifaceName(), "vcan0");
  }
  const double captured_s =
      1e-6 * static_cast<double>(seen.back().frame.time_us - seen.front().frame.time_us);
  const double logged_s =
      1e-6 * static_cast<double>((sent.back().frame.time_us - sent.front().frame.time_us) * kStretch);
  EXPECT_GT(captured_s, 0.8 * logged_s) << "canplayer -I must keep the log's timing";
  std::printf("log_replay: %zu frames replayed and captured in %.2f s (logged %.2f s), 0 dropped\n",
              seen.size(), captured_s, logged_s);
}
