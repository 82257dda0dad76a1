// SPDX-License-Identifier: MIT
#include "daemon/rt_loop.hpp"

#include <sys/epoll.h>
#include <sys/eventfd.h>
#include <sys/resource.h>
#include <sys/timerfd.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <ctime>
#include <limits>

#include "drivers/can_error.hpp"
#include "estimators/session_offset.hpp"

namespace gripforce::daemon {
namespace {

constexpr std::int64_t kNsPerS = 1'000'000'000;
constexpr std::int64_t kHeartbeatNs =
    100'000'000;  // the loop wakes at least every 100 ms (watchdog, re-open)
constexpr std::uint64_t kWarmupCycles = 1000;
constexpr int kEpollEvents = 4;

std::int64_t readClockNs(clockid_t clock) noexcept {
  timespec ts{};
  clock_gettime(clock, &ts);  // vDSO: no system call
  return ts.tv_sec * kNsPerS + ts.tv_nsec;
}

long long threadMinorFaults() noexcept {
  rusage ru{};
  if (getrusage(RUSAGE_THREAD, &ru) != 0) return -1;
  return ru.ru_minflt;
}

}  // namespace

Loop::Loop(const DaemonConfig& config, Parts parts)
    : config_(config), parts_(parts), engine_(config, &parts.estimators), heartbeat_ns_(kHeartbeatNs) {}

Loop::~Loop() {
  for (int fd : {epoll_fd_, event_fd_, clock_fd_}) {
    if (fd >= 0) ::close(fd);
  }
}

bool Loop::init(std::string& error) {
  epoll_fd_ = ::epoll_create1(EPOLL_CLOEXEC);
  event_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  clock_fd_ = ::timerfd_create(CLOCK_REALTIME, TFD_NONBLOCK | TFD_CLOEXEC);
  if (epoll_fd_ < 0 || event_fd_ < 0 || clock_fd_ < 0) {
    error = std::string("epoll/eventfd/timerfd: ") + std::strerror(errno);
    return false;
  }
  if (!armClockStepWatch()) {
    error = std::string("timerfd_settime(TFD_TIMER_CANCEL_ON_SET): ") + std::strerror(errno);
    return false;
  }
  socket_fd_ = parts_.socket.fd();
  for (int fd : {socket_fd_, event_fd_, clock_fd_}) {
    epoll_event ev{};
    ev.events = EPOLLIN;
    ev.data.fd = fd;
    if (::epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, fd, &ev) != 0) {
      error = std::string("epoll_ctl: ") + std::strerror(errno);
      return false;
    }
  }
  // The deadline is epoll_pwait2's nanosecond timeout (Linux 5.11): no timer file descriptor to arm and read
  // back, two system calls fewer per cycle. Probe it once here rather than fail in the loop.
  epoll_event probe{};
  const timespec zero{};
  if (::epoll_pwait2(epoll_fd_, &probe, 1, &zero, nullptr) < 0 && errno == ENOSYS) {
    error = "epoll_pwait2: not supported by this kernel (gripforced needs Linux 5.11 or newer)";
    return false;
  }
  engine_.setEstimator(parts_.estimators.inUse());
  syncRealtimeOffset();
  publish();
  return true;
}

void Loop::requestStop() noexcept {
  stop_.store(true, std::memory_order_release);
  wake();
}

void Loop::wake() noexcept {
  const std::uint64_t one = 1;
  [[maybe_unused]] const ssize_t n = ::write(event_fd_, &one, sizeof(one));
}

std::int64_t Loop::clockNs() noexcept {
  ++io_.clock_reads;
  last_ns_ = readClockNs(CLOCK_MONOTONIC);
  return last_ns_;
}

bool Loop::armClockStepWatch() noexcept {
  // A CLOCK_REALTIME timer that never expires but is cancelled when the clock is set (a step, a leap second):
  // then, and only then, the offset below is taken again. Slewing (NTP, adjtime) moves CLOCK_MONOTONIC with
  // CLOCK_REALTIME, so it leaves the offset alone.
  itimerspec never{};
  never.it_value.tv_sec = std::numeric_limits<std::int32_t>::max();  // 2038: far beyond any run
  return ::timerfd_settime(clock_fd_, TFD_TIMER_ABSTIME | TFD_TIMER_CANCEL_ON_SET, &never, nullptr) == 0;
}

void Loop::syncRealtimeOffset() noexcept {
  // Frames carry CLOCK_REALTIME kernel stamps; the loop reads only CLOCK_MONOTONIC per cycle and converts
  // with this offset, taken at start and after every clock step (armClockStepWatch): no read per cycle.
  io_.clock_reads += 2;
  const std::int64_t real_ns = readClockNs(CLOCK_REALTIME);
  last_ns_ = readClockNs(CLOCK_MONOTONIC);
  realtime_offset_us_ = (real_ns - last_ns_) / 1000;
}

int Loop::waitEvents(epoll_event* events, int max_events, std::int64_t wake_at_ns) noexcept {
  const std::int64_t wait_ns = std::max<std::int64_t>(0, wake_at_ns - last_ns_);
  const timespec timeout{static_cast<time_t>(wait_ns / kNsPerS), static_cast<long>(wait_ns % kNsPerS)};
  ++io_.syscalls;
  return ::epoll_pwait2(epoll_fd_, events, max_events, &timeout, nullptr);
}

void Loop::sendOutbox() noexcept {
  rt::Outbox& out = engine_.outbox();
  const std::int64_t start_ns = last_ns_;  // the wake-up, or the previous cycle's send
  // Latency field: from the cycle's last motor frame (kernel stamp, CLOCK_REALTIME) to now, just before the
  // frames leave.
  const std::int64_t now_ns = clockNs();
  const std::int64_t now_us = now_ns / 1000 + realtime_offset_us_;
  const double latency_us =
      out.last_frame_kernel_us > 0 ? static_cast<double>(now_us - out.last_frame_kernel_us) : 0.0;
  for (drv::CanFrame& frame : out.frames) engine_.codec().setForceLatency(frame, latency_us);
  std::size_t sent = 0;
  (void)drv::rt::sendBatch(parts_.socket, out.frames, sent);  // failures are counted per frame
  io_.frames_tx += sent;
  io_.tx_dropped += out.frames.size() - sent;
  for (const drv::CanFrame& frame : out.frames) {
    drv::CanFrame copy = frame;
    copy.time_us = now_us;
    parts_.recorder.push(copy);
  }
  parts_.compute.record((now_ns - start_ns) / 1000);
  if (out.last_frame_kernel_us > 0) parts_.latency.record(now_us - out.last_frame_kernel_us);
  if (engine_.onSent(now_ns) == rt::SendVerdict::kOverrunBurst) {
    dump_request_.store(static_cast<std::uint8_t>(DumpReason::kOverruns), std::memory_order_release);
  }
  if (engine_.counters().cycles == kWarmupCycles) {
    ++io_.syscalls;
    faults_at_warmup_ = threadMinorFaults();
  }
}

void Loop::drainSocket(std::int64_t now_ns) noexcept {
  bool went_down = false;
  // Bounded: a socket that keeps reporting down with nothing queued ends the drain after a few calls.
  for (int down_reads = 0; down_reads < 4;) {
    std::size_t count = 0;
    const drv::CanStatus s = drv::rt::receive(parts_.socket, rx_, count);
    // Frames in rx_[0, count) are valid whatever the status: handle them before acting on it.
    io_.frames_rx += count;
    for (std::size_t i = 0; i < count; ++i) {
      parts_.recorder.push(rx_[i]);
      if (engine_.onFrame(rx_[i], now_ns) != rt::CycleEvent::kNone) sendOutbox();
    }
    if (s == drv::CanStatus::kClosed) {
      went_down = true;
      break;
    }
    if (s == drv::CanStatus::kNetDown) {
      // vcan reports the down before the frames still queued: keep reading them, lose nothing.
      went_down = true;
      ++down_reads;
      continue;
    }
    if (s != drv::CanStatus::kOk || count < rx_.size()) break;  // empty, or the batch was not full
  }
  if (went_down) {
    linkDown();
  } else if (reopen_unconfirmed_) {
    // A drain without ENETDOWN on the re-opened socket: the interface really is back.
    reopen_unconfirmed_ = false;
    ++io_.reopens;
  }
  const std::uint32_t events = parts_.socket.errors().takeEvents();
  if ((events & drv::can_event::kBusOff) != 0) {
    ++io_.bus_off;
    if (config_.recorder.dump_on_fault) {
      dump_request_.store(static_cast<std::uint8_t>(DumpReason::kBusOff), std::memory_order_release);
    }
  }
}

void Loop::publish() noexcept {
  const rt::EngineCounters& e = engine_.counters();
  const rt::AssemblerCounters& a = engine_.assemblerCounters();
  const drv::CanSocketStats& s = parts_.socket.stats();
  LoopSnapshot snap;
  snap.cycles = e.cycles;
  snap.complete = e.complete;
  snap.stale = e.stale;
  snap.stale_deadline = a.stale_deadline;
  snap.stale_overtaken = a.stale_overtaken;
  snap.inconsistent = e.inconsistent;
  snap.degraded = e.degraded;
  snap.conflicts = a.conflicts;
  snap.out_of_window = a.out_of_window;
  snap.resyncs_evidence = a.resyncs_evidence;
  snap.abandoned = a.abandoned;
  snap.missed = a.missed_cycles;
  snap.duplicates = a.duplicates;
  snap.late = a.late;
  snap.resyncs = a.resyncs;
  snap.overruns = e.overruns;
  snap.frames_rx = io_.frames_rx;
  snap.frames_rejected = e.frames_rejected;
  snap.frames_tx = io_.frames_tx;
  snap.tx_dropped = io_.tx_dropped;
  snap.rx_dropped_kernel = s.rx_kernel_drops;
  snap.error_frames = s.rx_error_frames;
  snap.bus_off = io_.bus_off;
  snap.link_downs = io_.link_downs;
  snap.reopens = io_.reopens;
  snap.out_of_distribution = e.out_of_distribution;
  snap.model_swaps = e.model_swaps;
  snap.wakeups = io_.wakeups;
  snap.syscalls = io_.syscalls + s.syscalls - socket_syscalls_at_start_;
  snap.clock_reads = io_.clock_reads;
  if (const est::Estimator* est = engine_.estimator(); est != nullptr && est->sessionOffset() != nullptr) {
    const est::SessionOffsetStatus& so = *est->sessionOffset();
    for (std::size_t j = 0; j < est::kJaws; ++j) {
      snap.session_offset_state[j] = static_cast<std::uint64_t>(so.state[j]);
      snap.session_offset_nm[j] = so.offset_nm[j];
    }
  }
  parts_.status.publish(snap);
}

void Loop::linkDown() noexcept {
  if (link_down_) return;
  link_down_ = true;
  // bind() succeeds on an interface that is still down and the socket then reports ENETDOWN at once: the
  // same outage, retried at every heartbeat, not a new one.
  if (!reopen_unconfirmed_) ++io_.link_downs;
  // Stop polling the dead socket (it would report EPOLLERR at every wake-up); the heartbeat retries.
  ++io_.syscalls;
  ::epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, socket_fd_, nullptr);
}

void Loop::tryReopen() noexcept {
  // Between cycles only (nothing is pending while the link is down). reopen() does not allocate. Its
  // set-up system calls (socket, setsockopt, bind) are not counted: a reopen is not a steady cycle.
  if (parts_.socket.reopen() != drv::CanStatus::kOk) return;
  socket_fd_ = parts_.socket.fd();
  epoll_event ev{};
  ev.events = EPOLLIN;
  ev.data.fd = socket_fd_;
  ++io_.syscalls;
  if (::epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, socket_fd_, &ev) != 0) return;
  link_down_ = false;
  reopen_unconfirmed_ = true;  // counted once a drain shows the interface is up
  engine_.resetAssembly();
}

std::uint64_t Loop::run() {
  std::array<epoll_event, kEpollEvents> events{};
  // Per steady cycle (all its frames in one wake-up): epoll_pwait2, recvmmsg, sendmmsg = 3 system calls, and
  // 2 clock reads (the wake-up and the send). LoopSnapshot::syscalls/clock_reads count them (docs/daemon.md).
  socket_syscalls_at_start_ = parts_.socket.stats().syscalls;
  next_heartbeat_ns_ = clockNs() + heartbeat_ns_;
  while (!stop_.load(std::memory_order_acquire)) {
    const int n =
        waitEvents(events.data(), kEpollEvents, std::min(engine_.nextDeadlineNs(), next_heartbeat_ns_));
    ++io_.wakeups;
    const std::int64_t now_ns = clockNs();
    for (int i = 0; i < n; ++i) {
      const int fd = events[static_cast<std::size_t>(i)].data.fd;
      if (fd == event_fd_ || fd == clock_fd_) {
        std::uint64_t ticks = 0;
        ++io_.syscalls;
        [[maybe_unused]] const ssize_t r = ::read(fd, &ticks, sizeof(ticks));  // clock_fd_: ECANCELED
      }
      if (fd == clock_fd_) {
        // The wall clock was set: a system call and two reads, once per step, not per cycle.
        ++io_.syscalls;
        (void)armClockStepWatch();
        syncRealtimeOffset();
      }
    }
    if (link_down_) {
      if (now_ns >= next_heartbeat_ns_ - heartbeat_ns_ / 2) tryReopen();
    } else {
      drainSocket(now_ns);
    }
    // One cycle per call; more are done at once when a newer cycle completes and overtakes older ones. The
    // time is the latest clock read (the wake-up or the last send): no extra read.
    while (engine_.onTick(last_ns_) != rt::CycleEvent::kNone) sendOutbox();
    if (last_ns_ >= next_heartbeat_ns_) {
      next_heartbeat_ns_ = last_ns_ + heartbeat_ns_;
      // SO_RXQ_OVFL reports drops only with the next queued frame, so drops at the end of a burst or before
      // a silence would stay uncounted; one getsockopt per heartbeat (SO_MEMINFO) brings the count up to
      // date.
      if (!link_down_) (void)parts_.socket.syncKernelDrops();
    }
    publish();  // between cycles
  }
  if (faults_at_warmup_ >= 0) faults_after_warmup_.store(threadMinorFaults() - faults_at_warmup_);
  publish();
  return engine_.counters().cycles;
}

}  // namespace gripforce::daemon
