// SPDX-License-Identifier: MIT
// gripforced: the hard real-time grip force estimator daemon. main() builds everything once, then the calling
// thread becomes the real-time loop (daemon/rt_loop.hpp). A housekeeping thread at normal priority handles
// signals, hot reload, the flight recorder, logging and systemd notifications, off the real-time path.
#include <signal.h>
#include <spdlog/spdlog.h>
#include <systemd/sd-daemon.h>
#include <time.h>
#include <CLI/CLI.hpp>

#include <array>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>

#include "daemon/daemon_config.hpp"
#include "daemon/estimator_factory.hpp"
#include "daemon/flight_recorder.hpp"
#include "daemon/instance_lock.hpp"
#include "daemon/logging.hpp"
#include "daemon/loop_stats.hpp"
#include "daemon/realtime.hpp"
#include "daemon/rt_loop.hpp"
#include "drivers/can_socket.hpp"
#include "drivers/config_toml.hpp"
#include "drivers/link_monitor.hpp"
#include "estimators/session_offset.hpp"
#include "gripforce/version.hpp"

namespace gd = gripforce::daemon;
namespace drv = gripforce::drv;
namespace est = gripforce::est;

namespace {

// Meanings in kExitCodes below.
constexpr int kExitConfig = 2;
constexpr int kExitModel = 3;
constexpr int kExitCan = 4;
constexpr int kExitRealtime = 5;
constexpr int kExitInternal = 6;
constexpr int kExitInstance = 7;

struct ExitCode {
  int code;
  const char* meaning;
};
// The one table of exit codes: --help prints it, docs/daemon.md lists the same.
constexpr std::array kExitCodes{
    ExitCode{0, "clean stop (SIGTERM/SIGINT), or --check-config found nothing wrong"},
    ExitCode{kExitConfig, "bad command line or configuration (file:line:col: key: problem)"},
    ExitCode{kExitModel, "the model cannot be loaded"},
    ExitCode{kExitCan, "the CAN interface cannot be opened"},
    ExitCode{kExitRealtime, "a real-time setting failed and [realtime] required = true"},
    ExitCode{kExitInternal, "unexpected error at start-up or shut-down (out of memory, no thread)"},
    ExitCode{kExitInstance, "another gripforced already serves the interface"},
};

std::string exitCodesHelp() {
  std::string text = "Exit codes:";
  for (const ExitCode& e : kExitCodes) text += "\n  " + std::to_string(e.code) + "  " + e.meaning;
  return text;
}

struct Shared {
  gd::LoopStatus status;  ///< the loop's counters, published by the loop as one snapshot
  std::unique_ptr<gd::LatencyHistogram> latency;
  std::unique_ptr<gd::LatencyHistogram> compute;
  std::unique_ptr<gd::FlightRecorder> recorder;
  gd::EstimatorExchange estimators;
  std::unique_ptr<est::Estimator> slots[2];  ///< the one in use and the spare a reload fills
  std::atomic<bool> degraded{false};         ///< set by the main thread after housekeeping started
  std::atomic<bool> quit{false};  ///< set by the main thread: housekeeping returns (start-up failed)
};

// Housekeeping reads the loop only through Shared: the snapshot, the histograms (relaxed atomics) and the
// dump flag; never the loop's own objects.
std::string headline(const Shared& s, const gd::LoopSnapshot& c) {
  const auto lat = s.latency->summary();
  char buf[512];
  std::snprintf(
      buf, sizeof(buf),
      "cycles=%llu stale=%llu missed=%llu overruns=%llu ood=%llu rx=%llu rejected=%llu tx=%llu "
      "tx_dropped=%llu kernel_drops=%llu bus_off=%llu latency_us p50=%lld p99=%lld p99.9=%lld max=%lld%s",
      static_cast<unsigned long long>(c.cycles), static_cast<unsigned long long>(c.stale),
      static_cast<unsigned long long>(c.missed), static_cast<unsigned long long>(c.overruns),
      static_cast<unsigned long long>(c.out_of_distribution), static_cast<unsigned long long>(c.frames_rx),
      static_cast<unsigned long long>(c.frames_rejected), static_cast<unsigned long long>(c.frames_tx),
      static_cast<unsigned long long>(c.tx_dropped), static_cast<unsigned long long>(c.rx_dropped_kernel),
      static_cast<unsigned long long>(c.bus_off), static_cast<long long>(lat.p50_us),
      static_cast<long long>(lat.p99_us), static_cast<long long>(lat.p999_us),
      static_cast<long long>(lat.max_us), s.degraded.load() ? " DEGRADED" : "");
  return buf;
}

// The session-offset calibration (estimators/session_offset.hpp) when it changes: calibrating at start, then
// calibrated with its δ or failed (that jaw never valid until a restart).
void logSessionOffsetChange(const gd::LoopSnapshot& c, std::array<std::uint64_t, 2>& last) {
  if (c.session_offset_state == last) return;
  last = c.session_offset_state;
  std::string text;
  bool failed = false;
  for (std::size_t j = 0; j < 2; ++j) {
    const auto state = static_cast<est::SessionOffsetState>(c.session_offset_state[j]);
    failed = failed || state == est::SessionOffsetState::kFailed;
    text += fmt::format("{}{} {}", j == 0 ? "" : "; ", j == 0 ? "left" : "right", est::toString(state));
    if (state == est::SessionOffsetState::kCalibrated || state == est::SessionOffsetState::kFixed)
      text += fmt::format(", offset {:+.5f} N·m", c.session_offset_nm[j]);
    if (state == est::SessionOffsetState::kFailed) text += " (flag bit7, never valid until a restart)";
  }
  if (failed)
    spdlog::warn("session offset: {}", text);
  else
    spdlog::info("session offset: {}", text);
}

void logFullStatistics(const Shared& s) {
  const gd::LoopSnapshot c = s.status.read();
  spdlog::info("statistics: {}", headline(s, c));
  spdlog::info(
      "statistics: cycles complete={} (degraded={}) stale={} (deadline={} overtaken={}) "
      "inconsistent={} frames duplicates={} conflicts={} late={} out_of_window={} missed={} resyncs={} "
      "(by evidence={} abandoned={}) wakeups={} syscalls={} clock_reads={} model_swaps={} link_downs={} "
      "reopens={} error_frames={}",
      c.complete, c.degraded, c.stale, c.stale_deadline, c.stale_overtaken, c.inconsistent, c.duplicates,
      c.conflicts, c.late, c.out_of_window, c.missed, c.resyncs, c.resyncs_evidence, c.abandoned, c.wakeups,
      c.syscalls, c.clock_reads, c.model_swaps, c.link_downs, c.reopens, c.error_frames);
  for (const auto& [name, h] :
       {std::pair{"latency", s.latency.get()}, std::pair{"compute", s.compute.get()}}) {
    const auto x = h->summary();
    spdlog::info("statistics: {}_us n={} min={} avg={:.1f} p50={} p99={} p99.9={} max={} overflows={}", name,
                 x.count, x.min_us, x.avg_us, x.p50_us, x.p99_us, x.p999_us, x.max_us, x.overflows);
  }
}

void dumpRecorder(const Shared& s, gd::RecorderDumps& dumps, const gd::DaemonConfig& config,
                  const char* reason) {
  timespec real{};
  clock_gettime(CLOCK_REALTIME, &real);
  const auto mono = std::chrono::steady_clock::now().time_since_epoch();
  const gd::RecorderDumps::Result r =
      dumps.write(*s.recorder, config.can.interface, reason, real,
                  std::chrono::duration_cast<std::chrono::nanoseconds>(mono).count());
  using Kind = gd::RecorderDumps::Result::Kind;
  if (r.kind == Kind::kRateLimited) {
    // Logged once per quiet period, not per request: a flood of fake bus-off frames must not flood the log.
    if (r.skipped == 1)
      spdlog::warn("flight recorder: {} dump skipped: less than min_interval_s = {} s since the last one",
                   reason, config.recorder.min_interval_s);
  } else if (r.kind == Kind::kFailed) {
    spdlog::error("flight recorder: cannot write {}: {}", r.path.empty() ? config.recorder.directory : r.path,
                  r.error);
  } else {
    spdlog::warn("flight recorder: wrote {} frames to {} ({}; {} skipped before, {} old dumps deleted)",
                 r.frames, r.path, reason, r.skipped, r.deleted);
  }
}

void reloadModel(Shared& s, const gd::DaemonConfig& config, const std::string& model_path, gd::Loop& loop) {
  if (s.estimators.offerPending()) {
    spdlog::warn("reload: the previous model has not been taken by the loop yet; try again");
    return;
  }
  // The spare slot is neither in use nor offered, so it is safe to replace here, off the real-time path.
  const int spare = s.estimators.inUse() == s.slots[0].get() ? 1 : 0;
  std::string error;
  auto next = gd::buildEstimator(config, model_path, error);
  if (!next) {
    spdlog::error("reload: {}; the old model keeps running", error);
    return;
  }
  s.slots[spare] = std::move(next);
  if (!s.estimators.offer(s.slots[spare].get())) {
    spdlog::error("reload: could not offer the new model");
    return;
  }
  loop.wake();
  spdlog::info("reload: {} loaded and validated; the loop switches to it between cycles", model_path);
}

/// Logs what changed in the link's state (libsocketcan + netlink; drivers/link_monitor.hpp).
void superviseLink(gd::LinkSupervisor& link) {
  const auto now = std::chrono::steady_clock::now().time_since_epoch();
  for (const gd::LogLine& line :
       link.poll(std::chrono::duration_cast<std::chrono::microseconds>(now).count()))
    spdlog::log(line.level, "{}", line.text);
}

void housekeeping(Shared& s, const gd::DaemonConfig& config, const std::string& model_path, gd::Loop& loop,
                  const drv::CanSocket& socket, sigset_t signals) {
  // open() only learns the state (main() already warned if it is down); later polls report changes.
  gd::LinkSupervisor link;
  const bool supervised = link.open(config.can.interface, &socket.errors());
  if (!supervised)
    spdlog::warn("link: supervision of {} unavailable (netlink: {})", config.can.interface, link.error());
  gd::RecorderDumps dumps(config.recorder);
  using clock = std::chrono::steady_clock;
  const auto summary_period = config.statistics.summary_rate_hz > 0
                                  ? std::chrono::duration<double>(1.0 / config.statistics.summary_rate_hz)
                                  : std::chrono::duration<double>(0);
  auto next_summary = clock::now() + summary_period;
  std::uint64_t watchdog_usec = 0;
  const bool watchdog = sd_watchdog_enabled(0, &watchdog_usec) > 0;
  std::uint64_t last_wakeups = 0;
  std::array<std::uint64_t, 2> last_offset_state{};  // est::SessionOffsetState per jaw, as published
  for (;;) {
    timespec tick{0, 100'000'000};  // 100 ms: the loop's heartbeat period
    siginfo_t info{};
    const int sig = sigtimedwait(&signals, &info, &tick);
    if (s.quit.load()) return;
    if (sig == SIGTERM || sig == SIGINT) {
      spdlog::info("signal {}: stopping", sig == SIGTERM ? "SIGTERM" : "SIGINT");
      sd_notify(0, "STOPPING=1");
      loop.requestStop();
      return;
    }
    if (sig == SIGHUP) reloadModel(s, config, model_path, loop);
    if (sig == SIGUSR1) logFullStatistics(s);
    if (sig == SIGUSR2) dumpRecorder(s, dumps, config, "requested");
    switch (loop.takeDumpRequest()) {
      case gd::DumpReason::kBusOff:
        dumpRecorder(s, dumps, config, "bus-off");
        break;
      case gd::DumpReason::kOverruns:
        dumpRecorder(s, dumps, config, "overruns");
        break;
      case gd::DumpReason::kRequested:
        dumpRecorder(s, dumps, config, "requested");
        break;
      case gd::DumpReason::kNone:
        break;
    }
    if (supervised) superviseLink(link);
    const gd::LoopSnapshot snapshot = s.status.read();
    logSessionOffsetChange(snapshot, last_offset_state);
    const std::uint64_t wakeups = snapshot.wakeups;
    if (watchdog && wakeups != last_wakeups) sd_notify(0, "WATCHDOG=1");  // only while the loop advances
    last_wakeups = wakeups;
    if (summary_period.count() > 0 && clock::now() >= next_summary) {
      next_summary += std::chrono::duration_cast<clock::duration>(summary_period);
      const std::string line = headline(s, s.status.read());
      spdlog::info("{}", line);
      sd_notify(0, ("STATUS=" + line).c_str());
    }
  }
}

/// A down interface opens fine and then carries nothing: say so at start-up instead of running silently.
void warnIfLinkDown(const std::string& interface) {
  drv::LinkMonitor probe;
  drv::LinkMonitorConfig link;
  link.interface = interface;
  if (!probe.open(link)) return;  // housekeeping reports that supervision is unavailable
  const drv::LinkStatus& st = probe.poll(0);
  if (st.presence != drv::LinkPresence::kUp) {
    spdlog::warn("link: {} is {} at start-up: no frames until it is up (the loop re-opens it then)",
                 interface, drv::toString(st.presence));
  }
}

}  // namespace

static int run(int argc, char** argv) {
  CLI::App app{
      "gripforced: real-time grip force estimator. Reads motor frames from SocketCAN, writes force frames."};
  std::string config_path = "/etc/gripforce/gripforced.toml";
  std::string interface_override;
  std::string model_override;
  bool check_only = false;
  app.add_option("-c,--config", config_path, "configuration file (TOML; docs in config/gripforced.toml)")
      ->capture_default_str();
  app.add_option("-i,--interface", interface_override, "CAN interface, overrides [can] interface");
  app.add_option("-m,--model", model_override, "frozen model file, overrides [estimator] model_path");
  app.add_flag("--check-config", check_only, "validate the configuration and the model, then exit");
  app.set_version_flag("--version", std::string("gripforced ") + gripforce::kVersion + " (commit " +
                                        gripforce::kGitCommit + ")");
  app.footer(exitCodesHelp());
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);  // 0 for --help / --version
    return rc == 0 ? 0 : kExitConfig;
  }

  // Signals go to the housekeeping thread only. SIGHUP, SIGUSR1 and SIGUSR2 are blocked from the very start,
  // so one that arrives during start-up waits for it instead of killing the process (their default action).
  // SIGTERM and SIGINT keep their default action (terminate) until housekeeping exists: start-up can block
  // (a model path that is a FIFO, a slow file system), and stopping it must still work.
  sigset_t signals;
  sigemptyset(&signals);
  for (int sig : {SIGHUP, SIGUSR1, SIGUSR2}) sigaddset(&signals, sig);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  for (int sig : {SIGTERM, SIGINT}) sigaddset(&signals, sig);

  // The journal (priorities, no second timestamp) when stderr is the journal, else the console
  // (daemon/logging.hpp).
  (void)gd::setUpLogging("gripforced");

  gd::DaemonConfig config;
  try {
    config = gd::loadDaemonConfig(config_path);
  } catch (const drv::ConfigError& e) {
    spdlog::critical("configuration: {}", e.what());
    return kExitConfig;
  }
  if (!interface_override.empty()) config.can.interface = interface_override;
  if (const std::string problem = gd::stackPrefaultProblem(config.realtime.prefault_stack_kib);
      !problem.empty()) {
    spdlog::critical("configuration: {}: {}", config_path, problem);
    return kExitConfig;
  }
  const std::string model_path = model_override.empty() ? config.estimator.model_path : model_override;

  Shared s;
  std::string error;
  s.slots[0] = gd::buildEstimator(config, model_path, error);
  if (!s.slots[0]) {
    spdlog::critical("model: {}", error);
    return kExitModel;
  }
  if (check_only) {
    std::printf("%s: configuration OK; %s: model OK (%s)\n", config_path.c_str(), model_path.c_str(),
                est::toString(config.estimator.kind));
    return 0;
  }
  s.estimators.setInitial(s.slots[0].get());

  gd::InstanceLock instance;
  if (!instance.acquire(config.can.interface, error)) {
    spdlog::critical("{}", error);
    return kExitInstance;
  }

  drv::CanSocketConfig can;
  can.interface = config.can.interface;
  for (std::uint32_t i = 0; i < drv::kMotorCount; ++i)
    can.rx_ids.push_back(config.protocol.motor_base_id + i);
  can.error_frames = true;
  can.fd_frames = config.can.receive_fd_frames;
  drv::CanSocket socket;
  if (const drv::CanStatus st = socket.open(can); st != drv::CanStatus::kOk) {
    spdlog::critical("CAN interface {}: {} ({})", config.can.interface, drv::toString(st),
                     socket.describeLastError());
    return kExitCan;
  }
  warnIfLinkDown(config.can.interface);

  // Everything the loop touches is allocated here, before it starts.
  s.recorder = std::make_unique<gd::FlightRecorder>(gd::recorderCapacityFrames(config.recorder, config.loop));
  s.latency =
      std::make_unique<gd::LatencyHistogram>(static_cast<std::size_t>(config.statistics.histogram_max_us));
  s.compute =
      std::make_unique<gd::LatencyHistogram>(static_cast<std::size_t>(config.statistics.histogram_max_us));
  gd::Loop loop(config, gd::Loop::Parts{socket, *s.recorder, s.status, *s.latency, *s.compute, s.estimators});
  if (!loop.init(error)) {
    spdlog::critical("loop: {}", error);
    return kExitCan;
  }

  // From here SIGTERM/SIGINT wait for housekeeping too (blocked before the thread starts: it inherits the
  // mask).
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  std::thread keeper([&] { housekeeping(s, config, model_path, loop, socket, signals); });

  const gd::RealtimeReport rt = gd::applyRealtime(config.realtime);
  for (const auto& line : rt.failures) spdlog::warn("real-time: {}", line);
  s.degraded.store(rt.degraded());
  if (s.degraded.load() && config.realtime.required) {
    spdlog::critical("real-time settings are required ([realtime] required = true); exiting");
    s.quit.store(true);
    keeper.join();  // within one 100 ms housekeeping tick
    return kExitRealtime;
  }

  spdlog::info("gripforced {} on {}: {} model {}, period {} us, deadline {} periods{}", gripforce::kBuildId,
               config.can.interface, est::toString(config.estimator.kind), model_path,
               config.loop.control_period_us, config.loop.deadline_periods,
               s.degraded.load() ? ", DEGRADED (real-time settings failed)" : "");
  sd_notify(0, "READY=1");
  sd_notifyf(0, "STATUS=running on %s%s", config.can.interface.c_str(),
             s.degraded.load() ? " (degraded)" : "");

  const std::uint64_t cycles = loop.run();
  keeper.join();
  logFullStatistics(s);
  spdlog::info("stopped after {} cycles", cycles);
  return 0;
}

int main(int argc, char** argv) {
  // The loop itself never throws; this catches what start-up and shut-down can (allocation, thread creation,
  // logging), so the unit sees a message and an exit status instead of std::terminate.
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "gripforced: fatal: %s\n", e.what());
    return kExitInternal;
  }
}
