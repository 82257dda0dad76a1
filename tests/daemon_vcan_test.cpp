// SPDX-License-Identifier: MIT
// gripforced end to end over a real vcan interface: canplayer replays a recording, candump captures the force
// frames, and the capture is compared with the offline estimator (the daemon's own cycle code, no CAN) on the
// same log. Runs inside tools/with-vcan. Guests (UML, QEMU) are slow, so traffic is paced (one cycle per 4
// ms, motor frames only) and frames the kernel drops are tolerated only as stale outputs, never as
// valid-but-wrong ones.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <initializer_list>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "daemon/daemon_config.hpp"
#include "daemon/estimator_factory.hpp"
#include "drivers/candump_log.hpp"
#include "estimators/session_offset.hpp"
#include "support/temp_dir.hpp"
#include "tools/evaluation.hpp"

using namespace gripforce;

namespace {

const std::string kBin = GRIPFORCE_BINARY_DIR;
const std::string kData = kBin + "/test-data/daemon";

// A whole number from the environment, or `fallback` if unset; -1 if set but not a number in [lo, hi].
long envNumber(const char* name, long fallback, long lo, long hi) {
  const char* v = std::getenv(name);
  if (v == nullptr || *v == '\0') return fallback;
  char* end = nullptr;
  const long n = std::strtol(v, &end, 10);
  return *end == '\0' && n >= lo && n <= hi ? n : -1;
}

// One cycle per 4 ms, the whole replay log. Instrumented builds too slow for that in a guest (the tsan
// preset; docs/testing.md) stretch the period with GRIPFORCE_DAEMON_VCAN_PERIOD_US and replay only the first
// GRIPFORCE_DAEMON_VCAN_CYCLES cycles (at least 500: the fault test alters cycles 100 to 401).
const long kPeriodUs = envNumber("GRIPFORCE_DAEMON_VCAN_PERIOD_US", 4000, 1000, 1'000'000);
const long kMaxCycles = envNumber("GRIPFORCE_DAEMON_VCAN_CYCLES", 0, 500, 1'000'000);

class Settings : public testing::Environment {
 public:
  void SetUp() override {
    ASSERT_GT(kPeriodUs, 0) << "GRIPFORCE_DAEMON_VCAN_PERIOD_US must be a whole number of µs in [1000, 10^6]";
    ASSERT_GE(kMaxCycles, 0) << "GRIPFORCE_DAEMON_VCAN_CYCLES must be a whole number >= 500";
    if (kPeriodUs != 4000 || kMaxCycles != 0)
      std::printf("daemon_vcan: period %ld us, cycles %s\n", kPeriodUs,
                  kMaxCycles == 0 ? "all" : std::to_string(kMaxCycles).c_str());
  }
};
[[maybe_unused]] testing::Environment* const kSettings = testing::AddGlobalTestEnvironment(new Settings);

pid_t spawn(const std::string& command) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::execl("/bin/sh", "sh", "-c", ("exec " + command).c_str(), static_cast<char*>(nullptr));
    std::_Exit(127);
  }
  return pid;
}

int stop(pid_t pid, int sig) {
  ::kill(pid, sig);
  int status = 0;
  ::waitpid(pid, &status, 0);
  return status;
}

// A fresh directory per run: pids repeat across guest boots, so a pid-named one would be reused.
std::string tempDir() {
  static const gripforce::test::TempDir dir("daemon_vcan");
  return dir.path();
}

// Copies by plain reads and writes: std::filesystem::copy_file over an existing file on UML's hostfs has been
// seen to leave it truncated at 128 KiB.
void copyFile(const std::string& from, const std::string& to) {
  std::ifstream in(from, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), {});
  std::ofstream out(to, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.close();
  ASSERT_TRUE(in && out) << from << " -> " << to;
}

/// The test configuration; `realtime` and `recorder` are the keys of those sections (lines "key = value").
std::string writeConfig(const std::string& model, const std::string& realtime = "priority = 0\n",
                        const std::string& recorder = "", const std::string& name = "gripforced.toml",
                        const std::string& tables = "") {
  const std::string path = tempDir() + "/" + name;
  std::ofstream out(path);
  out << "[can]\ninterface = \"vcan0\"\n[estimator]\nkind = \"gp2\"\nmodel_path = \"" << model << "\"\n"
      << "[loop]\ncontrol_period_us = " << kPeriodUs << "\n[realtime]\n"
      << realtime << "[statistics]\nsummary_rate_hz = 0\n[recorder]\ndirectory = \"" << tempDir()
      << "/recorder\"\n"
      << recorder << tables;
  return path;
}

std::string readText(const std::string& path) {
  std::ifstream in(path);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

/// Starts gripforced with `config`, stderr to `err`, and waits (at most 10 s) for its start line.
pid_t startDaemon(const std::string& config, const std::string& err) {
  const pid_t d = spawn(kBin + "/daemon/gripforced --config " + config + " 2>" + err);
  for (int i = 0; i < 200 && readText(err).find(" on vcan0: ") == std::string::npos; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  return d;
}

/// The wait status of `pid` once it ended, or -1 (and it is SIGKILLed) if it did not within `timeout`.
int waitExit(pid_t pid, std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  int status = 0;
  while (std::chrono::steady_clock::now() < end) {
    if (::waitpid(pid, &status, WNOHANG) == pid) return status;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ::kill(pid, SIGKILL);
  ::waitpid(pid, &status, 0);
  return -1;
}

/// A counter from the final statistics line ("name=value"), or -1 if absent.
long long statistic(const std::string& log, const std::string& name) {
  const auto at = log.rfind(" " + name + "=");
  return at == std::string::npos ? -1 : std::atoll(log.c_str() + at + name.size() + 2);
}

daemon::DaemonConfig testConfig() {
  daemon::DaemonConfig c;
  c.loop.control_period_us = kPeriodUs;
  return c;
}

/// Runs gripforced on vcan0 with `config`, replays `log` with canplayer -I, and returns the captured force
/// frames. `during` runs (in this thread) after the daemon started and before the replay.
std::vector<cli::EstimateRow> runDaemon(const std::string& config, const std::string& log,
                                        std::string& stderr_text,
                                        const std::function<void(pid_t)>& during = {}) {
  static int run = 0;
  ++run;
  const std::string capture = tempDir() + "/capture" + std::to_string(run) + ".log";
  const std::string err = tempDir() + "/gripforced" + std::to_string(run) + ".stderr";
  const pid_t d = spawn(kBin + "/daemon/gripforced --config " + config + " 2>" + err);
  // An 8 MiB receive buffer (-r; root in the guest): a busy guest schedules candump late, and its default
  // queue then overflows and loses force frames the daemon did send.
  const pid_t c = spawn("candump -L -r 8388608 vcan0,210:7FE >" + capture);
  // Ready when it logged its start line (just before READY=1); candump binds meanwhile.
  for (int i = 0; i < 200; ++i) {
    std::ifstream e(err);
    const std::string text((std::istreambuf_iterator<char>(e)), {});
    if (text.find(" on vcan0: ") != std::string::npos) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  if (during) during(d);
  EXPECT_EQ(std::system(("canplayer -I " + log).c_str()), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const int status = stop(d, SIGTERM);
  EXPECT_TRUE(WIFEXITED(status)) << "gripforced did not exit on SIGTERM";
  EXPECT_EQ(WEXITSTATUS(status), 0);
  // candump may still be reading its queue in a busy guest; SIGINT would lose what it has not read yet (a
  // pair cut in two). Stop it once its output has not grown for 1 s (at most 10 s).
  std::uintmax_t size = 0;
  for (int quiet = 0, i = 0; quiet < 4 && i < 40; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
    std::error_code ec;
    const std::uintmax_t now = std::filesystem::file_size(capture, ec);
    quiet = (!ec && now == size) ? quiet + 1 : 0;
    size = ec ? 0 : now;
  }
  stop(c, SIGINT);
  std::ifstream in(err);
  stderr_text.assign(std::istreambuf_iterator<char>(in), {});
  std::uint64_t unpaired = 0;
  auto rows = cli::readCapturedForces(drv::readCandumpLog(capture), drv::ProtocolConfig{}, unpaired);
  EXPECT_EQ(unpaired, 0u) << "a force frame without its partner";
  return rows;
}

std::string pacedLog() {
  const std::string out = tempDir() + "/paced.log";
  const std::string cmd = kBin + "/tools/gripforce retime " + kData +
                          "/replay.log --motor-only --period-us " + std::to_string(kPeriodUs) + " -o " + out +
                          " >/dev/null";
  EXPECT_EQ(std::system(cmd.c_str()), 0);
  if (kMaxCycles > 0) {
    // Motor frames only: four per cycle.
    auto records = drv::readCandumpLog(out);
    if (records.size() > static_cast<std::size_t>(kMaxCycles) * 4) records.resize(kMaxCycles * 4);
    drv::CandumpWriter w;
    EXPECT_TRUE(w.open(out)) << w.error();
    for (const auto& r : records) EXPECT_TRUE(w.write(r.frame, r.ifaceName()));
    EXPECT_TRUE(w.close());
  }
  return out;
}

std::vector<cli::EstimateRow> offline(const std::vector<drv::CandumpRecord>& records,
                                      const std::string& model, const daemon::DaemonConfig& c = testConfig(),
                                      est::SessionOffsetStatus* session = nullptr) {
  std::string error;
  auto e = daemon::buildEstimator(c, model, error);
  EXPECT_TRUE(e) << error;
  auto rows = cli::replayOffline(records, c, e.get());
  if (session != nullptr && e != nullptr && e->sessionOffset() != nullptr) *session = *e->sessionOffset();
  return rows;
}

/// Every valid captured jaw output must equal the offline output of the same cycle and jaw, but for byte 7
/// (the measured latency) and flag bit5 (overrun); every invalid one must say why. Outputs are walked in
/// order and matched by sequence number. Counts are of jaw outputs, two per cycle.
struct Comparison {
  std::size_t valid = 0, invalid_flagged = 0, equal = 0, unmatched = 0, repeated = 0;
  std::map<std::size_t, const cli::EstimateRow*> live_of;  ///< reference cycle index -> its live output
};
Comparison compare(const std::vector<cli::EstimateRow>& live,
                   const std::vector<cli::EstimateRow>& reference) {
  Comparison r;
  // Placed by order, not by time: the daemon answers cycles in order, so each output is the first reference
  // cycle after the previous output's with its sequence number. (cli::placeOutputs also weighs the capture
  // times, which a busy guest distorts: a stall followed by a burst of backlog looks like a jump of 256.)
  // Wrong only if 256 cycles in a row lost both frames in the capture, which `unpaired` and the valid count
  // would show.
  std::vector<long> placed(live.size(), -1);
  std::size_t next = 0;
  for (std::size_t i = 0; i < live.size() && next < reference.size(); ++i) {
    const std::size_t m = next + static_cast<std::uint8_t>(live[i].sequence - reference[next].sequence);
    if (m >= reference.size()) break;
    placed[i] = static_cast<long>(m);
    next = m + 1;
  }
  int previous_seq = -1;
  for (std::size_t i = 0; i < live.size(); ++i) {
    const cli::EstimateRow& row = live[i];
    if (row.sequence == previous_seq) ++r.repeated;
    previous_seq = row.sequence;
    if (placed[i] < 0) {
      ++r.unmatched;
      continue;
    }
    const auto m = static_cast<std::size_t>(placed[i]);
    r.live_of[m] = &row;
    for (std::size_t j = 0; j < 2; ++j) {
      if ((row.jaw[j].flags & drv::force_flags::kValid) == 0) {
        const std::uint8_t why =
            drv::force_flags::kStale | drv::force_flags::kDegraded | drv::force_flags::kInconsistent;
        if ((row.jaw[j].flags & why) != 0) ++r.invalid_flagged;
        continue;
      }
      ++r.valid;
      // Bytes 0-4 (force, σ, sequence) and 6 (estimator) exactly; flags except bit5 (an overrun is timing,
      // not estimation: offline replay has none).
      bool same = true;
      for (int b : {0, 1, 2, 3, 4, 6}) same &= row.frames[j].data[b] == reference[m].frames[j].data[b];
      const std::uint8_t timing = drv::force_flags::kOverrun;
      same &= (row.frames[j].data[5] & ~timing) == (reference[m].frames[j].data[5] & ~timing);
      if (same) ++r.equal;
    }
  }
  return r;
}

}  // namespace

TEST(Gripforced, replayGivesOnePairPerCycleEqualToTheOfflineEstimatorBitForBit) {
  const std::string log = pacedLog();
  const auto records = drv::readCandumpLog(log);
  const auto reference = offline(records, kData + "/gp2.gpm");
  std::string err;
  const auto live = runDaemon(writeConfig(kData + "/gp2.gpm"), log, err);
  const Comparison c = compare(live, reference);
  std::printf("cycles in log %zu, outputs %zu, valid %zu (equal to offline %zu), stale/degraded %zu\n",
              reference.size(), live.size(), c.valid, c.equal, c.invalid_flagged);
  std::printf("gripforced:\n%s\n", err.c_str());
  EXPECT_EQ(c.repeated, 0u) << "a cycle was answered twice";
  EXPECT_EQ(c.unmatched, 0u) << "an output for a sequence that was never replayed";
  EXPECT_EQ(c.equal, c.valid) << "a valid force differs from the offline estimator";
  EXPECT_EQ(c.valid + c.invalid_flagged, 2 * live.size())
      << "an invalid output without a stale/degraded flag";
  EXPECT_LE(live.size(), reference.size());
  // A guest drops some frames under load (DEVELOPERS.md); each such cycle is stale, never valid. Most must
  // get through.
  EXPECT_GE(c.valid, 2 * reference.size() * 8 / 10);
}

TEST(Gripforced, faultyFramesNeverGiveAWrongValidForceAndCostOnlyTheirCycle) {
  const std::string clean = pacedLog();
  const auto records = drv::readCandumpLog(clean);
  const auto reference = offline(records, kData + "/gp2.gpm");
  // Faults by cycle index (4 motor frames each), spread over the log whatever its length (at least 400
  // cycles): drop one frame of cycle `lost`; a duplicate with different data inside `conflict`; cycle
  // `reorder` + 1's first frame before its last; cycle `repeat` again after the next; the left jaw's drive
  // reporting "not enabled" in `disabled`; one stray frame 100 cycles ahead in `stray`.
  const std::size_t n = records.size() / 4, lost = n / 8, conflict = 2 * n / 8, reorder = 3 * n / 8,
                    repeat = 4 * n / 8, disabled = 5 * n / 8, stray_at = 6 * n / 8;
  ASSERT_GE(n, 400u) << "the replay log is too short for the faults";
  std::vector<drv::CandumpRecord> faulty;
  for (std::size_t i = 0; i < records.size(); ++i) {
    const std::size_t cycle = i / 4, pos = i % 4;
    if (cycle == lost && pos == 3) continue;
    if (cycle == reorder && pos == 3) {
      faulty.push_back(records[i + 1]);  // 301's first frame overtakes
      faulty.push_back(records[i]);
      continue;
    }
    if (cycle == reorder + 1 && pos == 0) continue;  // already sent
    faulty.push_back(records[i]);
    if (cycle == conflict && pos == 1) {
      drv::CandumpRecord dup = records[i - 1];
      dup.frame.data[0] ^= 0x55;  // different position, same motor and sequence
      faulty.push_back(dup);
    }
    if (cycle == repeat + 1 && pos == 3) {
      for (std::size_t k = 0; k < 4; ++k) faulty.push_back(records[repeat * 4 + k]);
    }
    if (cycle == disabled && pos == 2) faulty.back().frame.data[7] = 0;  // motor 2, the left jaw: status 0x00
    if (cycle == stray_at && pos == 1) {
      drv::CandumpRecord stray = records[i];
      stray.frame.data[6] = static_cast<std::uint8_t>(stray.frame.data[6] + 100);
      faulty.push_back(stray);
    }
  }
  // Keep the replay's timestamps increasing (canplayer -I sleeps between them).
  for (std::size_t i = 1; i < faulty.size(); ++i) {
    faulty[i].frame.time_us = std::max(faulty[i].frame.time_us, faulty[i - 1].frame.time_us + 50);
  }
  const std::string path = tempDir() + "/faulty.log";
  {
    drv::CandumpWriter w;
    ASSERT_TRUE(w.open(path)) << w.error();
    for (const auto& r : faulty) ASSERT_TRUE(w.write(r.frame, "vcan0"));
    ASSERT_TRUE(w.close());
  }
  std::string err;
  const auto live = runDaemon(writeConfig(kData + "/gp2.gpm"), path, err);
  const Comparison c = compare(live, reference);
  std::printf("faulty replay: outputs %zu, valid %zu (equal %zu), stale/degraded %zu\n%s\n", live.size(),
              c.valid, c.equal, c.invalid_flagged, err.c_str());
  EXPECT_EQ(c.equal, c.valid) << "a valid force differs from the clean offline estimate";
  EXPECT_EQ(c.repeated, 0u) << "the repeated cycle was answered again";
  EXPECT_EQ(c.valid + c.invalid_flagged, 2 * live.size());
  // Cycle by cycle on the offline replay of the same faulty log, which runs the daemon's engine (so it is
  // deterministic where a busy guest's capture may miss a cycle), then the daemon's own outputs where
  // captured.
  const Comparison o = compare(offline(faulty, kData + "/gp2.gpm"), reference);
  auto flagsOf = [](const Comparison& from, std::size_t cycle, std::size_t jaw) -> int {
    const auto it = from.live_of.find(cycle);
    return it == from.live_of.end() ? -1 : it->second->jaw[jaw].flags;
  };
  const int incomplete = flagsOf(o, lost, 0), conflicting = flagsOf(o, conflict, 0),
            reordered = flagsOf(o, reorder, 0);
  ASSERT_GE(incomplete, 0) << "the cycle with a lost frame got no output at all";
  EXPECT_EQ(incomplete & drv::force_flags::kValid, 0) << "the incomplete cycle was sent valid";
  EXPECT_NE(incomplete & drv::force_flags::kStale, 0);
  ASSERT_GE(conflicting, 0) << "the cycle with a conflicting frame got no output at all";
  EXPECT_EQ(conflicting & drv::force_flags::kValid, 0)
      << "the cycle with two different frames was sent valid";
  EXPECT_NE(conflicting & drv::force_flags::kInconsistent, 0);
  EXPECT_NE(reordered & drv::force_flags::kValid, 0) << "a frame reordered across cycles cost its cycle";
  const int disabled_left = flagsOf(o, disabled, 0), right = flagsOf(o, disabled, 1);
  EXPECT_EQ(disabled_left & drv::force_flags::kValid, 0) << "a disabled jaw drive's force was sent valid";
  EXPECT_NE(disabled_left & drv::force_flags::kDegraded, 0);
  EXPECT_NE(right & drv::force_flags::kValid, 0) << "the right jaw's drive was enabled";
  for (std::size_t k = stray_at + 1; k < stray_at + 11; ++k)
    EXPECT_NE(flagsOf(o, k, 0) & drv::force_flags::kValid, 0) << "output stopped after one stray frame";
  EXPECT_EQ(o.repeated, 0u);
  // Every cycle answered once, each jaw valid or saying why not.
  EXPECT_EQ(o.valid + o.invalid_flagged, 2 * reference.size());
  for (std::size_t k : {lost, conflict, reorder, disabled, stray_at + 1}) {
    for (std::size_t j = 0; j < 2; ++j) {
      const int l = flagsOf(c, k, j);
      if (l < 0) continue;  // not captured
      // A busy guest may deliver the reordered frames past the cycle's deadline: then the live cycle is
      // stale (held, never valid) where the offline one is complete. Safe, and timing, not estimation.
      const bool late = (l & ~drv::force_flags::kOverrun) == drv::force_flags::kStale &&
                        (flagsOf(o, k, j) & drv::force_flags::kValid) != 0;
      if (late) {
        std::printf("cycle %zu jaw %zu: stale live (the guest was late), valid offline\n", k, j);
        continue;
      }
      EXPECT_EQ(l & ~drv::force_flags::kOverrun, flagsOf(o, k, j)) << "cycle " << k << " jaw " << j;
    }
  }
}

TEST(Gripforced, fixedSessionOffsetGivesTheOfflineEstimatorsForcesBitForBit) {
  const std::string table =
      "[session_offset]\nmode = \"fixed\"\ntorque_offset_left_nm = 0.004\n"
      "torque_offset_right_nm = -0.003\n";
  const std::string config = writeConfig(kData + "/gp2.gpm", "priority = 0\n", "", "fixed.toml", table);
  const std::string log = pacedLog();
  const auto records = drv::readCandumpLog(log);
  const auto reference = offline(records, kData + "/gp2.gpm", daemon::loadDaemonConfig(config));
  const auto plain = offline(records, kData + "/gp2.gpm");
  std::string err;
  const auto live = runDaemon(config, log, err);
  const Comparison c = compare(live, reference);
  EXPECT_EQ(c.unmatched, 0u);
  EXPECT_GT(c.valid, live.size());  // most of both jaws' outputs
  EXPECT_EQ(c.equal, c.valid) << "a valid force differs from the offline estimator with the same offset";
  // The offset changed the forces (the comparison is not of two uncorrected runs).
  std::size_t differ = 0;
  for (std::size_t k = 0; k < reference.size() && k < plain.size(); ++k)
    differ += reference[k].jaw[0].force_n != plain[k].jaw[0].force_n;
  EXPECT_GT(differ, reference.size() / 2);
  EXPECT_NE(err.find("session offset: left fixed, offset +0.00400 N·m; right fixed, offset -0.00300 N·m"),
            std::string::npos)
      << err;
}

TEST(Gripforced, startupSessionOffsetFlagsItsWindowThenLogsTheOffsetItFound) {
  // A session that starts with the simulator's free-motion routine (4 s of its 5 s) and a 4 mN·m drive
  // offset, paced to the test's control period: the window is those 4000 cycles. Pacing slows the motion by
  // kPeriodUs / 1000 µs, so the speed thresholds are scaled with it.
  const std::string raw = tempDir() + "/free_start.log", log = tempDir() + "/free_start_paced.log";
  ASSERT_EQ(
      std::system(
          (kBin +
           "/tools/gripforce sim --duration-s 5 --seed 5 --free-start-s 4 --torque-offset-nm 0.004 -o " +
           raw + " >/dev/null && " + kBin + "/tools/gripforce retime " + raw + " --motor-only --period-us " +
           std::to_string(kPeriodUs) + " -o " + log + " >/dev/null")
              .c_str()),
      0);
  const double period_s = static_cast<double>(kPeriodUs) * 1e-6;
  const double slow = 1e-3 / period_s;
  const std::string table =
      "[session_offset]\nmode = \"startup\"\nwindow_s = " + std::to_string(3999.5 * period_s) +
      "\nmin_speed_rad_s = " + std::to_string(0.05 * slow) +
      "\ncoulomb_speed_rad_s = " + std::to_string(0.02 * slow) + "\n";
  const std::string config = writeConfig(kData + "/gp2.gpm", "priority = 0\n", "", "startup.toml", table);
  const auto records = drv::readCandumpLog(log);
  est::SessionOffsetStatus expected{};
  const auto reference = offline(records, kData + "/gp2.gpm", daemon::loadDaemonConfig(config), &expected);
  ASSERT_EQ(expected.state[0], est::SessionOffsetState::kCalibrated) << est::describe(expected);
  ASSERT_EQ(expected.state[1], est::SessionOffsetState::kCalibrated) << est::describe(expected);
  EXPECT_NEAR(expected.offset_nm[0], 0.004, 1e-3) << est::describe(expected);
  std::string err;
  const auto live = runDaemon(config, log, err);
  ASSERT_FALSE(live.empty());
  const std::size_t window_cycles = 4000;
  std::size_t flagged = 0, valid_after = 0, flagged_after = 0;
  for (std::size_t k = 0; k < live.size(); ++k) {
    for (const auto& jaw : live[k].jaw) {
      const bool uncalibrated = (jaw.flags & drv::force_flags::kUncalibrated) != 0;
      if (k + 1 < window_cycles) {
        flagged += uncalibrated;
        EXPECT_FALSE(jaw.flags & drv::force_flags::kValid) << "cycle " << k << " of the window is valid";
      } else if (k > window_cycles + 5) {
        valid_after += (jaw.flags & drv::force_flags::kValid) != 0;
        flagged_after +=
            uncalibrated && expected.state[&jaw - live[k].jaw.data()] == est::SessionOffsetState::kCalibrated;
      }
    }
  }
  EXPECT_EQ(flagged, 2 * (window_cycles - 1)) << "every output of the window carries bit 7";
  EXPECT_EQ(flagged_after, 0u);
  EXPECT_GT(valid_after, live.size() - window_cycles);  // most of both jaws' outputs after the window
  EXPECT_NE(err.find("session offset: left calibrating"), std::string::npos) << err;
  // The δ the daemon logs is the offline replay's (frames a busy guest drops in the window move it a little).
  const auto at = err.find("session offset: left calibrated, offset ");
  ASSERT_NE(at, std::string::npos) << err;
  const double live_nm =
      std::atof(err.c_str() + at + std::strlen("session offset: left calibrated, offset "));
  EXPECT_NEAR(live_nm, expected.offset_nm[0], 2e-4) << err;
}

TEST(Gripforced, badModelOnSighupKeepsTheOldModelRunning) {
  const std::string model = tempDir() + "/reload.gpm";
  copyFile(kData + "/gp2.gpm", model);
  const std::string log = pacedLog();
  std::string err;
  const auto live = runDaemon(writeConfig(model), log, err, [&](pid_t d) {
    std::ofstream(model, std::ios::binary | std::ios::trunc) << "not a model";
    ::kill(d, SIGHUP);
  });
  EXPECT_NE(err.find("reload:"), std::string::npos) << err;
  EXPECT_NE(err.find("the old model keeps running"), std::string::npos) << err;
  // vcan0 was up from the start: its first supervision poll is no news (daemon/logging.hpp, LinkSupervisor).
  EXPECT_EQ(err.find("up again"), std::string::npos) << err;
  const auto reference = offline(drv::readCandumpLog(log), kData + "/gp2.gpm");
  const Comparison c = compare(live, reference);
  EXPECT_GE(c.valid, 2 * reference.size() * 8 / 10);
  EXPECT_EQ(c.equal, c.valid);
}

TEST(Gripforced, goodModelOnSighupIsSwappedBetweenCycles) {
  const std::string model = tempDir() + "/swap.gpm";
  copyFile(kData + "/gp2.gpm", model);
  const std::string log = pacedLog();
  std::string err;
  const auto live = runDaemon(writeConfig(model), log, err, [&](pid_t d) {
    copyFile(kData + "/gp2_other.gpm", model);
    ::kill(d, SIGHUP);
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
  });
  EXPECT_NE(err.find("loaded and validated"), std::string::npos) << err;
  // Swapped before the replay: every valid output is the other model's.
  const auto reference = offline(drv::readCandumpLog(log), kData + "/gp2_other.gpm");
  const Comparison c = compare(live, reference);
  EXPECT_GE(c.valid, 2 * reference.size() * 8 / 10);
  EXPECT_EQ(c.equal, c.valid);
}

TEST(Gripforced, statisticsOnSigusr1DuringTheReplayAreOneConsistentSnapshot) {
  const std::string log = pacedLog();
  std::string err;
  std::thread asker;
  // 20 requests 100 ms apart, all within the replay (≥ 2 s at any pacing): housekeeping reads the loop's
  // counters while the loop counts, which is what the snapshot is for (and what the tsan preset checks).
  const auto live = runDaemon(writeConfig(kData + "/gp2.gpm"), log, err, [&](pid_t d) {
    asker = std::thread([d] {
      for (int i = 0; i < 20; ++i) {
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
        ::kill(d, SIGUSR1);
      }
    });
  });
  if (asker.joinable()) asker.join();
  EXPECT_FALSE(live.empty());
  // Each SIGUSR1 (and the final statistics) logs the headline, then the cycle counters, of one snapshot.
  std::istringstream lines(err);
  std::string line;
  unsigned long long cycles = 0, stale = 0, previous = 0;
  int blocks = 0;
  bool have_headline = false;
  while (std::getline(lines, line)) {
    unsigned long long c = 0, s = 0, complete = 0, degraded = 0, stale2 = 0, deadline = 0, overtaken = 0,
                       inconsistent = 0;
    const auto at = line.find("statistics: ");
    if (at == std::string::npos) continue;
    const char* text = line.c_str() + at;
    if (std::sscanf(text, "statistics: cycles=%llu stale=%llu", &c, &s) == 2) {
      cycles = c;
      stale = s;
      have_headline = true;
    } else if (std::sscanf(text,
                           "statistics: cycles complete=%llu (degraded=%llu) stale=%llu (deadline=%llu "
                           "overtaken=%llu) inconsistent=%llu",
                           &complete, &degraded, &stale2, &deadline, &overtaken, &inconsistent) == 6) {
      ASSERT_TRUE(have_headline) << line;
      ++blocks;
      EXPECT_LE(degraded, complete) << line;
      EXPECT_EQ(complete + stale2 + inconsistent, cycles) << "not one snapshot: " << line;
      EXPECT_EQ(stale2, stale) << line;
      EXPECT_EQ(deadline + overtaken, stale2) << line;
      EXPECT_GE(cycles, previous) << "counters went back";
      previous = cycles;
      have_headline = false;
    }
  }
  // Standard signals do not queue: a SIGUSR1 that arrives while another is pending is merged with it, which a
  // busy guest's housekeeping thread (writing a recorder dump, say) makes likely. So not every request gets
  // its own block; some must, and every block must be one snapshot.
  EXPECT_GE(blocks, 3) << "20 requested and the final statistics\n" << err;
  EXPECT_LE(blocks, 21) << err;
  std::printf("SIGUSR1: 20 sent, %d statistics blocks logged (the final one included)\n", blocks);
  EXPECT_GE(previous, live.size()) << "the final statistics count every cycle answered";
}

TEST(Gripforced, requiredRealtimeSettingThatFailsExitsFiveInsteadOfHanging) {
  // CPU 1023 is online nowhere, so the affinity step fails even as root in the guest.
  const std::string config =
      writeConfig(kData + "/gp2.gpm", "priority = 0\ncpu = 1023\nrequired = true\n", "", "rt.toml");
  const std::string err = tempDir() + "/required.stderr";
  const pid_t d = spawn(kBin + "/daemon/gripforced --config " + config + " 2>" + err);
  const int status = waitExit(d, std::chrono::seconds(20));
  const std::string text = readText(err);
  ASSERT_NE(status, -1) << "gripforced hung after the failed required setting\n" << text;
  ASSERT_TRUE(WIFEXITED(status)) << text;
  EXPECT_EQ(WEXITSTATUS(status), 5) << text;
  EXPECT_NE(text.find("CPU affinity failed"), std::string::npos) << text;
  EXPECT_EQ(text.find(" on vcan0: "), std::string::npos) << "started (and would send READY=1)\n" << text;
}

TEST(Gripforced, sigtermDuringStartUpStopsItWhileTheModelReadBlocks) {
  // On /dev/shm where there is one: the QEMU guest's root (and so /tmp) is the host's over 9p, which makes no
  // FIFOs; User-Mode Linux's hostfs does, and has no /dev/shm.
  struct stat shm {};
  const bool have_shm = ::stat("/dev/shm", &shm) == 0 && S_ISDIR(shm.st_mode);
  const std::string fifo = (have_shm ? std::string("/dev/shm") : tempDir()) + "/gripforced_model_" +
                           std::to_string(::getpid()) + ".fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0) << fifo << ": " << std::strerror(errno);
  const std::string config = writeConfig(fifo, "priority = 0\n", "", "fifo.toml");
  const pid_t d = spawn(kBin + "/daemon/gripforced --config " + config + " 2>" + tempDir() + "/fifo.stderr");
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // blocked in open() of the FIFO by now
  ::kill(d, SIGTERM);
  const int status = waitExit(d, std::chrono::seconds(10));
  ASSERT_NE(status, -1) << "SIGTERM during start-up was ignored (only SIGKILL stopped it)";
  EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGTERM);
  ::unlink(fifo.c_str());
}

TEST(Gripforced, secondInstanceOnTheSameInterfaceExitsSevenAndTheFirstRunsOn) {
  const std::string config = writeConfig(kData + "/gp2.gpm", "priority = 0\n", "", "twice.toml");
  const std::string err1 = tempDir() + "/first.stderr", err2 = tempDir() + "/second.stderr";
  const pid_t first = startDaemon(config, err1);
  ASSERT_NE(readText(err1).find(" on vcan0: "), std::string::npos) << readText(err1);
  const pid_t second = spawn(kBin + "/daemon/gripforced --config " + config + " 2>" + err2);
  const int status = waitExit(second, std::chrono::seconds(20));
  const std::string text = readText(err2);
  ASSERT_NE(status, -1) << text;
  ASSERT_TRUE(WIFEXITED(status)) << text;
  EXPECT_EQ(WEXITSTATUS(status), 7) << text;
  EXPECT_NE(text.find("another gripforced already serves vcan0"), std::string::npos) << text;
  EXPECT_EQ(::waitpid(first, nullptr, WNOHANG), 0) << "the first instance is gone";
  const int first_status = stop(first, SIGTERM);
  EXPECT_TRUE(WIFEXITED(first_status) && WEXITSTATUS(first_status) == 0) << readText(err1);
}

TEST(Gripforced, startOnADownInterfaceWarnsAndCountsOneLinkDownNotOnePerHeartbeat) {
  ASSERT_EQ(std::system("ip link set vcan0 down"), 0);
  const std::string config = writeConfig(kData + "/gp2.gpm", "priority = 0\n", "", "down.toml");
  const std::string err = tempDir() + "/down.stderr";
  const pid_t d = startDaemon(config, err);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // 15 heartbeats while down
  const int up = std::system("ip link set vcan0 up");
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));  // re-opened at the next heartbeat
  const int status = stop(d, SIGTERM);
  const std::string text = readText(err);
  ASSERT_EQ(up, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << text;
  EXPECT_NE(text.find("link: vcan0 is down at start-up"), std::string::npos) << text;
  EXPECT_EQ(statistic(text, "link_downs"), 1) << text;
  EXPECT_EQ(statistic(text, "reopens"), 1) << text;
}

TEST(Gripforced, floodOfFakeBusOffFramesWritesOneDumpMode0600) {
  const std::string dir = tempDir() + "/flood";
  std::filesystem::remove_all(dir);
  const std::string config =
      writeConfig(kData + "/gp2.gpm", "priority = 0\n", "min_interval_s = 60.0\n", "flood.toml");
  // The recorder directory of this test only (a second [recorder] directory key would be a duplicate).
  {
    std::string text = readText(config);
    const std::string from = tempDir() + "/recorder";
    text.replace(text.find(from), from.size(), dir);
    std::ofstream(config, std::ios::trunc) << text;
  }
  const std::string err = tempDir() + "/flood.stderr";
  const pid_t d = startDaemon(config, err);
  // Any local raw-CAN process can send an error frame claiming bus-off.
  for (int i = 0; i < 10; ++i) {
    EXPECT_EQ(std::system("cansend vcan0 20000040#0000000000000000"), 0);
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  ::kill(d, SIGUSR2);  // rate-limited as well
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const int status = stop(d, SIGTERM);
  const std::string text = readText(err);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << text;
  std::vector<std::filesystem::path> dumps;
  for (const auto& e : std::filesystem::directory_iterator(dir)) dumps.push_back(e.path());
  ASSERT_EQ(dumps.size(), 1u) << text;
  EXPECT_NE(dumps[0].filename().string().find("-bus-off.log"), std::string::npos);
  EXPECT_EQ(std::filesystem::status(dumps[0]).permissions() & std::filesystem::perms::all,
            std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
  EXPECT_EQ(std::filesystem::status(dir).permissions() & std::filesystem::perms::all,
            std::filesystem::perms::owner_all);
  EXPECT_NE(text.find("dump skipped: less than min_interval_s"), std::string::npos) << text;
  EXPECT_GE(statistic(text, "bus_off"), 2) << "the frames were not seen as bus-off\n" << text;
}

namespace {
// The system calls a systemd SystemCallFilter= group allows, nested groups expanded.
std::set<std::string> syscallGroup(const std::string& group) {
  std::set<std::string> out;
  FILE* p = ::popen(("systemd-analyze syscall-filter --no-pager " + group).c_str(), "r");
  if (p == nullptr) return out;
  std::string text;
  char buf[4096];
  for (std::size_t n; (n = std::fread(buf, 1, sizeof(buf), p)) > 0;) text.append(buf, n);
  ::pclose(p);
  std::istringstream lines(text);
  std::string line;
  std::getline(lines, line);  // the group's own name
  while (std::getline(lines, line)) {
    std::istringstream words(line);
    std::string w;
    if (!(words >> w) || w[0] == '#') continue;
    if (w[0] == '@') {
      out.merge(syscallGroup(w));
    } else {
      out.insert(w);
    }
  }
  return out;
}
}  // namespace

TEST(Gripforced, everySystemCallItMakesIsAllowedByTheUnitsSystemCallFilter) {
  // The unit's filter: SystemCallFilter= lines, an allow list then ~deny lists
  // (systemd/gripforced.service.in, as configured into the build tree).
  std::set<std::string> allowed;
  std::ifstream unit(std::string(GRIPFORCE_BINARY_DIR) + "/systemd/gripforced.service");
  for (std::string line; std::getline(unit, line);) {
    if (!line.starts_with("SystemCallFilter=")) continue;
    std::istringstream groups(line.substr(std::strlen("SystemCallFilter=")));
    for (std::string g; groups >> g;) {
      if (g[0] == '~') {
        for (const std::string& call : syscallGroup(g.substr(1))) allowed.erase(call);
      } else {
        allowed.merge(syscallGroup(g));
      }
    }
  }
  ASSERT_GT(allowed.size(), 100u) << "no SystemCallFilter= allow list in the unit";
  const std::string trace = tempDir() + "/strace.txt";
  const std::string err = tempDir() + "/strace.stderr";
  // SCHED_FIFO and affinity too (root in the guest), so their calls are in the trace.
  const std::string config = writeConfig(kData + "/gp2.gpm", "priority = 10\ncpu = 0\n", "", "strace.toml");
  // Everything it does in service: start-up, the loop on a replay, reload, statistics, a dump, the stop.
  const pid_t d =
      spawn("strace -f -qq -o " + trace + " " + kBin + "/daemon/gripforced --config " + config + " 2>" + err);
  for (int i = 0; i < 400 && readText(err).find(" on vcan0: ") == std::string::npos; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_NE(readText(err).find(" on vcan0: "), std::string::npos) << readText(err) << readText(trace);
  // Signals go to the daemon, strace's child; strace exits with its exit status.
  pid_t daemon_pid = 0;
  std::istringstream(readText("/proc/" + std::to_string(d) + "/task/" + std::to_string(d) + "/children")) >>
      daemon_pid;
  ASSERT_GT(daemon_pid, 0);
  EXPECT_EQ(std::system(("canplayer -I " + pacedLog() + " >/dev/null").c_str()), 0);
  for (int sig : {SIGHUP, SIGUSR1, SIGUSR2}) {
    ::kill(daemon_pid, sig);
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
  }
  ::kill(daemon_pid, SIGTERM);
  const int status = waitExit(d, std::chrono::seconds(20));
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << readText(err);
  std::set<std::string> used, denied;
  std::istringstream lines(readText(trace));
  for (std::string line; std::getline(lines, line);) {
    // "PID  name(args) = result"; resumed calls, signals and exits have no "name(".
    const auto start = line.find_first_not_of(' ', line.find(' '));
    const auto paren = line.find('(', start);
    if (start == std::string::npos || paren == std::string::npos) continue;
    const std::string name = line.substr(start, paren - start);
    if (name.empty() || name.find_first_not_of("abcdefghijklmnopqrstuvwxyz0123456789_") != std::string::npos)
      continue;
    used.insert(name);
    if (allowed.count(name) == 0) denied.insert(name);
  }
  // The calls the real-time set-up and the loop make must be in the trace, or it missed the daemon.
  // (ThreadSanitizer's runtime intercepts mlockall and never makes the call.)
#if defined(__SANITIZE_THREAD__)
  const std::initializer_list<const char*> expected = {"sched_setscheduler", "sched_setaffinity",
                                                       "epoll_pwait2", "recvmmsg", "sendmmsg"};
#else
  const std::initializer_list<const char*> expected = {
      "mlockall", "sched_setscheduler", "sched_setaffinity", "epoll_pwait2", "recvmmsg", "sendmmsg"};
#endif
  for (const char* call : expected)
    EXPECT_EQ(used.count(call), 1u) << call << " not in the trace:\n" << readText(trace).substr(0, 2000);
  // ProcSubset=pid and ProtectProc=invisible leave /proc/self and /proc/<own pid> only. glibc's malloc also
  // reads /proc/sys/vm/overcommit_memory (arena.c, check_may_shrink_heap); hidden, it shrinks heaps with
  // madvise instead of a remap, which is harmless.
  std::istringstream opens(readText(trace));
  for (std::string line; std::getline(opens, line);) {
    const auto at = line.find("\"/proc/");
    if (at == std::string::npos || line.find("open") == std::string::npos) continue;
    const std::string path = line.substr(at + 1, line.find('"', at + 1) - at - 1);
    const bool own = path == "/proc/sys/vm/overcommit_memory" || path.starts_with("/proc/self/") ||
                     path.starts_with("/proc/thread-self/") ||
                     path.starts_with("/proc/" + std::to_string(daemon_pid) + "/");
    EXPECT_TRUE(own) << "reads " << path << ", which ProcSubset=pid/ProtectProc=invisible hide: " << line;
  }
  std::string list;
  for (const std::string& n : denied) list += " " + n;
  EXPECT_TRUE(denied.empty()) << "system calls the unit's filter would kill it for:" << list;
  std::printf("system calls made: %zu, all allowed by the unit's filter\n", used.size());
}
