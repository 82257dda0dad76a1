// SPDX-License-Identifier: MIT
// The real-time loop itself, in this process, over a real vcan interface (inside tools/with-vcan), as a soak:
// 10⁵ cycles (GRIPFORCE_RT_LOOP_CYCLES for more) with mixed faults injected on a schedule. After start-up it
// allocates nothing, takes no page fault and does not grow, answers every cycle exactly once, and counts
// exactly the faults injected: counted with the allocation hook, getrusage(RUSAGE_THREAD) minor faults,
// /proc/self/statm and the loop's own counters, never timed.
#include "daemon/rt_loop.hpp"

#include <gtest/gtest.h>

#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <thread>

#include <Eigen/Cholesky>
#include <Eigen/Dense>

#include "daemon/estimator_factory.hpp"
#include "daemon/realtime.hpp"
#include "drivers/candump_log.hpp"
#include "estimators/gp_kernel.hpp"
#include "estimators/gp_model_format.hpp"
#include "support/alloc_counter.hpp"

using namespace gripforce;

namespace {
const std::string kData = std::string(GRIPFORCE_BINARY_DIR) + "/test-data/daemon";

// 10⁵ cycles. GRIPFORCE_RT_LOOP_CYCLES lowers that for instrumented builds too slow for it in a guest (the
// tsan preset sets it; docs/testing.md); 0 if it is not a number of at least 2000 (warm-up is 1000).
std::uint64_t cyclesToRun() {
  const char* v = std::getenv("GRIPFORCE_RT_LOOP_CYCLES");
  if (v == nullptr || *v == '\0') return 100'000;
  char* end = nullptr;
  const unsigned long long n = std::strtoull(v, &end, 10);
  return *end == '\0' && n >= 2000 ? n : 0;
}

// Deadlines far beyond any stall of a guest, so that a cycle goes stale only by a fault injected (then the
// next cycle overtakes it) and the counts are exact; no RT kernel here, and the counts do not depend on it.
daemon::DaemonConfig soakConfig() {
  daemon::DaemonConfig config;
  config.can.interface = "vcan0";
  config.realtime.priority = 0;
  config.loop.deadline_periods = 5000.0;
  config.loop.resync_s = 30.0;
  return config;
}

/// What a Loop runs on over vcan0: a socket for the motor IDs, recorder, status, histograms, and the loop.
struct LoopParts {
  LoopParts(const daemon::DaemonConfig& config, daemon::EstimatorExchange& exchange,
            std::size_t recorder_frames)
      : recorder(recorder_frames),
        loop(config, daemon::Loop::Parts{socket, recorder, status, latency, compute, exchange}) {}
  /// Opens the socket and initialises the loop; false with the reason.
  bool open(const daemon::DaemonConfig& config, std::string& error) {
    drv::CanSocketConfig can;
    can.interface = config.can.interface;
    for (std::uint32_t i = 0; i < 4; ++i) can.rx_ids.push_back(config.protocol.motor_base_id + i);
    if (socket.open(can) != drv::CanStatus::kOk) {
      error = socket.describeLastError() + " (run in tools/with-vcan)";
      return false;
    }
    return loop.init(error);
  }
  drv::CanSocket socket;
  daemon::FlightRecorder recorder;
  daemon::LoopStatus status;
  daemon::LatencyHistogram latency{10'000};
  daemon::LatencyHistogram compute{10'000};
  daemon::Loop loop;
};

/// The motor frames of the daemon test data's replay log.
std::vector<drv::MotorFeedback> replayMotors(const drv::Codec& codec) {
  std::vector<drv::MotorFeedback> motors;
  for (const auto& r : drv::readCandumpLog(kData + "/replay.log")) {
    drv::MotorFeedback m;
    if (codec.decodeMotor(r.frame, m) == drv::DecodeStatus::kOk) motors.push_back(m);
  }
  return motors;
}

// Resident set size [pages] of this process.
long residentPages() {
  std::ifstream statm("/proc/self/statm");
  long size = 0, resident = -1;
  statm >> size >> resident;
  return resident;
}

// The fault injected into cycle k (at most one per cycle; none in warm-up or the last cycles). Distinct
// primes so that every kind recurs throughout the run.
enum class Fault { kNone, kLostFrame, kRepeat, kConflict, kStrayFarAhead, kJawDriveDisabled };
Fault faultOf(std::uint64_t k, std::uint64_t cycles) {
  if (k < 1000 || k + 10 >= cycles) return Fault::kNone;
  if (k % 97 == 5) return Fault::kLostFrame;
  if (k % 89 == 7) return Fault::kRepeat;
  if (k % 83 == 11) return Fault::kConflict;
  if (k % 79 == 13) return Fault::kStrayFarAhead;
  if (k % 73 == 17) return Fault::kJawDriveDisabled;
  return Fault::kNone;
}

// `strace -c`'s table: calls per system call name (columns: % time, seconds, usecs/call, calls, [errors],
// syscall).
std::map<std::string, std::uint64_t> straceCalls(const std::string& path) {
  std::map<std::string, std::uint64_t> calls;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) {
    std::istringstream words(line);
    std::vector<std::string> w;
    for (std::string x; words >> x;) w.push_back(x);
    if (w.size() < 5 || w[0].find_first_not_of("0123456789.") != std::string::npos || w.back() == "total")
      continue;
    calls[w.back()] = std::stoull(w[3]);
  }
  return calls;
}

// The tracer of thread tid of this process (0: none).
int tracerOf(pid_t tid) {
  std::ifstream status("/proc/self/task/" + std::to_string(tid) + "/status");
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("TracerPid:", 0) == 0) return std::atoi(line.c_str() + 10);
  }
  return -1;
}

bool pinToCpu0() {
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(0, &set);
  return pthread_setaffinity_np(pthread_self(), sizeof(set), &set) == 0;
}
/// A GP2 model with N training points per jaw, factorised here (this test links no training code): its load
/// is what a SIGHUP reload of a large model costs.
est::GpModel largeGp2Model(const est::InstrumentMap& instrument, std::size_t n) {
  est::GpModel model;
  model.features.kind = est::EstimatorKind::kGp2;
  model.features.instrument = instrument;
  model.provenance.tool_version = "rt_loop_test";
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> q(-1.0, 1.0), tau(-0.1, 0.1);
  for (est::GpJawModel& m : model.jaws) {
    m.dims = 2;
    m.hyper.length_scale = {1.2, 1.2, 0.0, 0.0};
    for (std::size_t i = 0; i < n; ++i) {
      m.inputs.push_back(q(rng));
      m.inputs.push_back(tau(rng));
      m.targets.push_back(10.0 * m.inputs[2 * i] + 50.0 * m.inputs[2 * i + 1]);
    }
    for (std::size_t k = 0; k < 2; ++k) {
      double mean = 0.0, var = 0.0;
      for (std::size_t i = 0; i < n; ++i) mean += m.inputs[2 * i + k] / static_cast<double>(n);
      for (std::size_t i = 0; i < n; ++i)
        var += std::pow(m.inputs[2 * i + k] - mean, 2) / static_cast<double>(n);
      m.norm.input_mean[k] = mean;
      m.norm.input_scale[k] = std::sqrt(var);
      m.range_min[k] = m.range_max[k] = m.inputs[k];
      for (std::size_t i = 0; i < n; ++i) {
        m.range_min[k] = std::min(m.range_min[k], m.inputs[2 * i + k]);
        m.range_max[k] = std::max(m.range_max[k], m.inputs[2 * i + k]);
      }
    }
    double ym = 0.0, yv = 0.0;
    for (double y : m.targets) ym += y / static_cast<double>(n);
    for (double y : m.targets) yv += (y - ym) * (y - ym) / static_cast<double>(n);
    m.norm.output_mean_n = ym;
    m.norm.output_scale_n = std::sqrt(yv);
    m.ood_latent_sd_n = 1e9;
    const auto ni = static_cast<Eigen::Index>(n);
    Eigen::MatrixXd k(ni, ni);
    Eigen::VectorXd ys(ni);
    const double sf2 = m.hyper.signal_sd * m.hyper.signal_sd, sn2 = m.hyper.noise_sd * m.hyper.noise_sd;
    for (std::size_t i = 0; i < n; ++i) {
      ys(static_cast<Eigen::Index>(i)) = est::standardisedTarget(m.targets[i], m.norm);
      for (std::size_t j = 0; j < n; ++j) {
        double r2 = 0.0;
        for (std::size_t c = 0; c < 2; ++c)
          r2 += est::seDistanceTerm(est::standardisedInput(m.inputs[2 * i + c], m.norm, c) -
                                        est::standardisedInput(m.inputs[2 * j + c], m.norm, c),
                                    est::inverseSquaredLength(m.hyper.length_scale[c]));
        k(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) =
            est::seKernel(r2, sf2) + (i == j ? sn2 : 0.0);
      }
    }
    const Eigen::LLT<Eigen::MatrixXd> llt(k);
    const Eigen::VectorXd alpha = llt.solve(ys);
    m.alpha.assign(alpha.data(), alpha.data() + ni);
    const Eigen::MatrixXd l = llt.matrixL();
    for (Eigen::Index i = 0; i < ni; ++i)
      for (Eigen::Index j = 0; j <= i; ++j) m.chol.push_back(l(i, j));
  }
  return model;
}
}  // namespace

TEST(Loop, soakWithMixedFaultsCountsEachExactlyAllocatesNothingAndStaysFlat) {
  const std::uint64_t kCycles = cyclesToRun();
  ASSERT_GT(kCycles, 0u) << "GRIPFORCE_RT_LOOP_CYCLES must be a whole number >= 2000";
  if (kCycles != 100'000)
    std::printf("GRIPFORCE_RT_LOOP_CYCLES: %llu cycles\n", static_cast<unsigned long long>(kCycles));
  const daemon::DaemonConfig config = soakConfig();
  std::string error;
  auto estimator = daemon::buildEstimator(config, kData + "/gp2.gpm", error);
  ASSERT_TRUE(estimator) << error;
  daemon::EstimatorExchange exchange;
  exchange.setInitial(estimator.get());

  LoopParts parts(config, exchange, 60'000);
  ASSERT_TRUE(parts.open(config, error)) << error;
  daemon::Loop& loop = parts.loop;
  daemon::LoopStatus& status = parts.status;

  // Motor frames of a simulated recording, repeated with a running sequence number.
  const drv::Codec codec;
  const std::vector<drv::MotorFeedback> motors = replayMotors(codec);
  ASSERT_GE(motors.size(), 400u);

  long rss_warm = -1;
  std::thread sender([&] {
    drv::CanSocket tx;
    if (tx.open("vcan0") != drv::CanStatus::kOk) {
      loop.requestStop();
      return;
    }
    for (std::uint64_t k = 0; k < kCycles; ++k) {
      // At most 16 cycles (64 frames, well inside the socket's receive queue) ahead of the loop: a flood
      // would only measure drops. Sleeping, not spinning: UML has one CPU and every sched_yield is a slow
      // system call.
      while (status.read().cycles + 16 < k) {
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      }
      if (k == 2000) rss_warm = residentPages();
      const Fault fault = faultOf(k, kCycles);
      auto send = [&](drv::MotorFeedback m) {
        drv::CanFrame f;
        (void)codec.encodeMotor(m, f);
        while (drv::rt::send(tx, f) == drv::CanStatus::kWouldBlock) std::this_thread::yield();
      };
      for (std::size_t i = 0; i < 4; ++i) {
        drv::MotorFeedback m = motors[(k * 4 + i) % (motors.size() / 4 * 4)];
        m.sequence = static_cast<std::uint8_t>(k);
        if (fault == Fault::kLostFrame && i == 3) continue;
        if (fault == Fault::kJawDriveDisabled && i == 2) m.status = 0;
        send(m);
        if (fault == Fault::kRepeat && i == 1) send(m);
        if (fault == Fault::kConflict && i == 2) {
          m.torque_nm += 0.01;
          send(m);
        }
        if (fault == Fault::kStrayFarAhead && i == 0) {
          m.sequence = static_cast<std::uint8_t>(k + 100);
          send(m);
        }
      }
    }
    for (daemon::LoopSnapshot c = status.read(); c.cycles < kCycles && c.wakeups < 50 * kCycles;
         c = status.read()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    loop.requestStop();
  });

  const daemon::RealtimeReport rt = daemon::applyRealtime(config.realtime);
  EXPECT_TRUE(rt.memory_locked) << (rt.failures.empty() ? "" : rt.failures[0]);
  test::AllocationScope scope;
  const std::uint64_t cycles = loop.run();
  const std::size_t allocations = scope.count();
  sender.join();

  const long rss_end = residentPages();

  std::array<std::uint64_t, 6> injected{};
  for (std::uint64_t k = 0; k < kCycles; ++k) ++injected[static_cast<std::size_t>(faultOf(k, kCycles))];
  auto n = [&](Fault f) { return injected[static_cast<std::size_t>(f)]; };
  const daemon::LoopSnapshot c = status.read();
  std::printf(
      "cycles %llu (complete %llu, degraded %llu, stale %llu, inconsistent %llu), frames duplicated %llu, "
      "conflicting %llu, out of window %llu, late %llu; kernel drops %llu, force frames sent %llu; "
      "allocations "
      "in the loop %zu, minor faults after warm-up %lld, resident pages after warm-up %ld, at the end %ld, "
      "compute p50 %lld us\n",
      static_cast<unsigned long long>(cycles), static_cast<unsigned long long>(c.complete),
      static_cast<unsigned long long>(c.degraded), static_cast<unsigned long long>(c.stale),
      static_cast<unsigned long long>(c.inconsistent), static_cast<unsigned long long>(c.duplicates),
      static_cast<unsigned long long>(c.conflicts), static_cast<unsigned long long>(c.out_of_window),
      static_cast<unsigned long long>(c.late), static_cast<unsigned long long>(c.rx_dropped_kernel),
      static_cast<unsigned long long>(c.frames_tx), allocations, loop.minorFaultsAfterWarmup(), rss_warm,
      rss_end, static_cast<long long>(parts.compute.summary().p50_us));
  EXPECT_GE(cycles, kCycles);
  EXPECT_EQ(allocations, 0u) << "the loop allocated";
#if defined(__SANITIZE_THREAD__)
  // ThreadSanitizer's runtime faults on the loop thread for its own bookkeeping of the synchronisation it
  // models on file descriptors (two threads ping-ponging over a socketpair take ~240 minor faults per 19,000
  // messages under -fsanitize=thread, 0 without): the count measures the instrumentation, not the loop. It is
  // asserted in every other build (docs/testing.md).
  // Its shadow memory grows the resident set likewise.
  std::printf("ThreadSanitizer build: the page-fault count and resident pages above are not checked\n");
#else
  EXPECT_EQ(loop.minorFaultsAfterWarmup(), 0) << "the loop page-faulted after warm-up";
  EXPECT_LE(rss_end, rss_warm) << "resident memory grew after warm-up";
#endif
  // Every cycle answered exactly once, and each fault counted as what it is (a dropped frame in the kernel
  // would make the counts unequal, so it is asserted first).
  ASSERT_EQ(c.rx_dropped_kernel, 0u) << "the sender is paced to stay inside the socket's queue";
  EXPECT_EQ(c.cycles, cycles) << "the last snapshot is the loop's final count";
  EXPECT_EQ(c.cycles, kCycles);
  EXPECT_EQ(c.frames_tx + c.tx_dropped, 2 * kCycles);
  EXPECT_EQ(c.stale, n(Fault::kLostFrame));
  EXPECT_EQ(c.stale_overtaken, n(Fault::kLostFrame));
  EXPECT_EQ(c.inconsistent, n(Fault::kConflict));
  EXPECT_EQ(c.conflicts, n(Fault::kConflict));
  EXPECT_EQ(c.duplicates, n(Fault::kRepeat));
  EXPECT_EQ(c.out_of_window, n(Fault::kStrayFarAhead));
  EXPECT_EQ(c.degraded, n(Fault::kJawDriveDisabled));
  EXPECT_EQ(c.complete, kCycles - n(Fault::kLostFrame) - n(Fault::kConflict));
  EXPECT_EQ(c.late + c.missed + c.resyncs + c.resyncs_evidence + c.abandoned, 0u);
  EXPECT_GT(n(Fault::kJawDriveDisabled), 0u);
}

// A steady cycle's cost, counted by the loop (LoopSnapshot::syscalls, clock_reads) and by strace attached to
// the loop thread alone, so a system call the loop forgot to count shows up. Each cycle's four motor frames
// are queued before the loop can run (the sender is SCHED_FIFO on the loop's CPU and sends them in one
// sendmmsg), as a bus adapter that hands over a cycle's frames together would: one wake-up per cycle. Goal
// (issue 14): at most 4 system calls and 2 clock reads per cycle. In a guest clock_gettime is a system call
// (no vDSO clock source): there strace sees the clock reads too, and they must equal the loop's count.
TEST(Loop, steadyCycleCostsAtMostFourSystemCallsAndTwoClockReads) {
  constexpr std::uint64_t kWarm = 1100;  // past the engine's warm-up (its page-fault sample)
  constexpr std::uint64_t kSteady = 1000;
  const daemon::DaemonConfig config = soakConfig();
  std::string error;
  auto estimator = daemon::buildEstimator(config, kData + "/gp2.gpm", error);
  ASSERT_TRUE(estimator) << error;
  daemon::EstimatorExchange exchange;
  exchange.setInitial(estimator.get());
  LoopParts parts(config, exchange, 1000);
  ASSERT_TRUE(parts.open(config, error)) << error;
  daemon::Loop& loop = parts.loop;
  daemon::LoopStatus& status = parts.status;
  const drv::Codec codec;
  const std::vector<drv::MotorFeedback> motors = replayMotors(codec);
  ASSERT_GE(motors.size(), 400u);
  ASSERT_TRUE(pinToCpu0());
  const pid_t loop_tid = gettid();
  const std::string trace = ::testing::TempDir() + "rt_loop_strace.txt";

  std::string failure;
  daemon::LoopSnapshot before, after;
  std::map<std::string, std::uint64_t> traced;
  std::thread sender([&] {
    auto fail = [&](std::string why) {
      failure = std::move(why);
      loop.requestStop();
    };
    sched_param fifo{};
    fifo.sched_priority = 10;
    if (!pinToCpu0() || pthread_setschedparam(pthread_self(), SCHED_FIFO, &fifo) != 0)
      return fail("sender: CPU 0 at SCHED_FIFO refused (the test runs as root in tools/with-vcan)");
    drv::CanSocket tx;
    if (tx.open("vcan0") != drv::CanStatus::kOk) return fail("sender: vcan0: " + tx.describeLastError());
    auto waitAnswered = [&](std::uint64_t k) {
      while (status.read().cycles < k) std::this_thread::sleep_for(std::chrono::microseconds(200));
    };
    auto sendCycle = [&](std::uint64_t k) {
      std::array<drv::CanFrame, 4> frames;
      for (std::size_t i = 0; i < 4; ++i) {
        drv::MotorFeedback m = motors[(k * 4 + i) % (motors.size() / 4 * 4)];
        m.sequence = static_cast<std::uint8_t>(k);
        (void)codec.encodeMotor(m, frames[i]);
      }
      std::size_t sent = 0;
      return drv::rt::sendBatch(tx, frames, sent) == drv::CanStatus::kOk && sent == 4;
    };
    for (std::uint64_t k = 0; k < kWarm; ++k) {
      waitAnswered(k);
      if (!sendCycle(k)) return fail("sender: sendmmsg: " + tx.describeLastError());
    }
    waitAnswered(kWarm);
    const std::string pid = std::to_string(loop_tid);
    const char* argv[] = {"strace", "-c", "-o", trace.c_str(), "-p", pid.c_str(), nullptr};
    pid_t strace_pid = -1;
    if (posix_spawnp(&strace_pid, "strace", nullptr, nullptr, const_cast<char* const*>(argv), environ) != 0)
      return fail("strace could not be started (tools/install-deps installs it)");
    for (int i = 0; i < 1000 && tracerOf(loop_tid) != strace_pid; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    if (tracerOf(loop_tid) != strace_pid) return fail("strace did not attach to the loop thread in 10 s");
    before = status.read();
    for (std::uint64_t k = kWarm; k < kWarm + kSteady; ++k) {
      waitAnswered(k);
      if (!sendCycle(k)) return fail("sender: sendmmsg: " + tx.describeLastError());
    }
    waitAnswered(kWarm + kSteady);
    after = status.read();
    kill(strace_pid, SIGINT);
    int wstatus = 0;
    waitpid(strace_pid, &wstatus, 0);
    traced = straceCalls(trace);
    loop.requestStop();
  });
  (void)loop.run();
  sender.join();
  ASSERT_TRUE(failure.empty()) << failure;

  const std::uint64_t cycles = after.cycles - before.cycles;
  const std::uint64_t wakeups = after.wakeups - before.wakeups;
  const std::uint64_t syscalls = after.syscalls - before.syscalls;
  const std::uint64_t clock_reads = after.clock_reads - before.clock_reads;
  const std::uint64_t traced_clock = traced.count("clock_gettime") != 0 ? traced["clock_gettime"] : 0;
  std::uint64_t traced_total = 0;
  std::string kinds;
  for (const auto& [name, n] : traced) {
    traced_total += n;
    kinds += " " + name + "=" + std::to_string(n);
  }
  std::printf(
      "steady: %llu cycles, %llu wake-ups, %llu system calls (%.2f per cycle), %llu clock reads (%.2f per "
      "cycle); strace on the loop thread:%s\n",
      static_cast<unsigned long long>(cycles), static_cast<unsigned long long>(wakeups),
      static_cast<unsigned long long>(syscalls), static_cast<double>(syscalls) / static_cast<double>(cycles),
      static_cast<unsigned long long>(clock_reads),
      static_cast<double>(clock_reads) / static_cast<double>(cycles), kinds.c_str());
  ASSERT_EQ(cycles, kSteady);
  EXPECT_LE(syscalls, 4 * cycles) << "goal: at most 4 system calls per steady cycle";
  // A wake-up that completes no cycle (a heartbeat while the sender waits, the wait strace interrupts when it
  // attaches) reads the clock once: 2 per cycle plus 1 per such wake-up.
  ASSERT_GE(wakeups, cycles);
  const std::uint64_t idle_wakeups = wakeups - cycles;
  EXPECT_LE(idle_wakeups, cycles / 100) << "at most 1 % of the wake-ups complete no cycle";
  EXPECT_LE(clock_reads, 2 * cycles + idle_wakeups) << "goal: at most 2 clock reads per steady cycle";
  // strace sees what the loop counted, give or take the wait in progress at attach and detach and the
  // publish that follows each count.
  for (const char* counted : {"epoll_pwait2", "recvmmsg", "sendmmsg", "getsockopt", "read", "getrusage",
                              "epoll_ctl", "timerfd_settime", "clock_gettime"}) {
    traced_total -= traced.count(counted) != 0 ? traced[counted] : 0;
  }
  EXPECT_EQ(traced_total, 0u) << "a system call the loop does not count:" << kinds;
  const std::uint64_t traced_counted = traced["epoll_pwait2"] + traced["recvmmsg"] + traced["sendmmsg"] +
                                       traced["getsockopt"] + traced["read"];
  EXPECT_LE(traced_counted, syscalls + 3) << kinds;
  EXPECT_GE(traced_counted + 3, syscalls) << kinds;
  EXPECT_EQ(traced["sendmmsg"], cycles) << "one sendmmsg per cycle for both force frames";
  if (traced_clock > 0) {
    // A guest: clock_gettime is a system call here, and strace's count checks the loop's.
    EXPECT_LE(traced_clock, clock_reads + 2);
    EXPECT_GE(traced_clock + 2, clock_reads);
  }
}
// A SIGHUP reload as daemon/main.cpp's housekeeping does it (buildEstimator into the spare slot, then offer,
// then wake), here of an N = 1000 float32 model, repeatedly while the loop runs. Proved with counts: the loop
// thread allocates nothing and takes no page fault after warm-up (a load on the loop thread would do both, it
// allocates megabytes), the loop answers cycles *during* every load (cycles counted at each load's start and
// end), every reload is swapped in exactly once, and no cycle goes stale, is missed or late.
TEST(Loop, hotReloadsLoadOffTheLoopThreadAndNeverStallACycle) {
  constexpr int kReloads = 3;
  daemon::DaemonConfig config = soakConfig();  // only a loop stopped by a load could miss deadlines this long
  config.estimator.variance_mode = est::GpVarianceMode::kFloat32;  // the costliest load but grid's
  const std::string model_path = testing::TempDir() + "rt_loop_reload_n1000.gpm";
  {
    const std::vector<std::uint8_t> bytes =
        est::serialiseGpModel(largeGp2Model(config.protocol.instrument, 1000));
    std::ofstream out(model_path, std::ios::binary);
    out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
    ASSERT_TRUE(out.good());
  }
  std::string error;
  std::unique_ptr<est::Estimator> slots[2];
  slots[0] = daemon::buildEstimator(config, model_path, error);
  ASSERT_TRUE(slots[0]) << error;
  daemon::EstimatorExchange exchange;
  exchange.setInitial(slots[0].get());

  LoopParts parts(config, exchange, 60'000);
  ASSERT_TRUE(parts.open(config, error)) << error;
  daemon::Loop& loop = parts.loop;
  daemon::LoopStatus& status = parts.status;
  // Motor frames of a simulated recording, repeated with a running sequence number.
  const drv::Codec codec;
  const std::vector<drv::MotorFeedback> motors = replayMotors(codec);
  ASSERT_GE(motors.size(), 400u);

  std::atomic<bool> reloads_done{false};
  std::array<std::uint64_t, kReloads> cycles_at_start{}, cycles_at_end{};
  int reload_failures = 0;
  std::thread housekeeping([&] {
    while (status.read().cycles < 2000) std::this_thread::sleep_for(std::chrono::milliseconds(5));  // warm-up
    for (int r = 0; r < kReloads; ++r) {
      while (exchange.offerPending()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
      const int spare = exchange.inUse() == slots[0].get() ? 1 : 0;
      cycles_at_start[static_cast<std::size_t>(r)] = status.read().cycles;
      std::string why;
      auto next = daemon::buildEstimator(config, model_path, why);
      cycles_at_end[static_cast<std::size_t>(r)] = status.read().cycles;
      if (!next) {
        ++reload_failures;
        continue;
      }
      slots[spare] = std::move(next);
      if (!exchange.offer(slots[spare].get())) ++reload_failures;
      loop.wake();
    }
    while (exchange.offerPending()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    reloads_done = true;
  });
  std::uint64_t sent = 0;
  std::thread sender([&] {
    drv::CanSocket tx;
    if (tx.open("vcan0") != drv::CanStatus::kOk) {
      loop.requestStop();
      return;
    }
    std::uint64_t extra = 0;
    for (std::uint64_t k = 0; extra < 1000; ++k) {
      if (reloads_done) ++extra;  // 1000 more cycles after the last swap
      while (status.read().cycles + 16 < k) std::this_thread::sleep_for(std::chrono::microseconds(200));
      for (std::size_t i = 0; i < 4; ++i) {
        drv::MotorFeedback m = motors[(k * 4 + i) % (motors.size() / 4 * 4)];
        m.sequence = static_cast<std::uint8_t>(k);
        drv::CanFrame f;
        (void)codec.encodeMotor(m, f);
        while (drv::rt::send(tx, f) == drv::CanStatus::kWouldBlock) std::this_thread::yield();
      }
      sent = k + 1;
    }
    for (daemon::LoopSnapshot c = status.read(); c.cycles < sent && c.wakeups < 50 * sent; c = status.read())
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    loop.requestStop();
  });
  test::AllocationScope scope;
  const std::uint64_t cycles = loop.run();
  const std::size_t allocations = scope.count();
  sender.join();
  housekeeping.join();
  const daemon::LoopSnapshot c = status.read();
  std::printf("cycles %llu, model swaps %llu, stale %llu; cycles answered during each load:",
              static_cast<unsigned long long>(cycles), static_cast<unsigned long long>(c.model_swaps),
              static_cast<unsigned long long>(c.stale));
  for (int r = 0; r < kReloads; ++r)
    std::printf(" %llu", static_cast<unsigned long long>(cycles_at_end[static_cast<std::size_t>(r)] -
                                                         cycles_at_start[static_cast<std::size_t>(r)]));
  std::printf("\n");
  EXPECT_EQ(reload_failures, 0);
  EXPECT_EQ(c.model_swaps, static_cast<std::uint64_t>(kReloads));
  EXPECT_EQ(allocations, 0u) << "the loop thread allocated: a load ran on it";
  EXPECT_EQ(loop.minorFaultsAfterWarmup(), 0) << "the loop page-faulted after warm-up";
  for (int r = 0; r < kReloads; ++r)
    EXPECT_GT(cycles_at_end[static_cast<std::size_t>(r)], cycles_at_start[static_cast<std::size_t>(r)])
        << "no cycle was answered while reload " << r << " loaded: the loop waited for it";
  ASSERT_EQ(c.rx_dropped_kernel, 0u);
  EXPECT_EQ(c.cycles, sent);
  EXPECT_EQ(c.complete, sent);
  EXPECT_EQ(c.stale + c.late + c.missed + c.resyncs + c.resyncs_evidence + c.abandoned, 0u);
  std::remove(model_path.c_str());
}
