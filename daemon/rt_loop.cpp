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

#include "drivers/can_error.hpp"

namespace gripforce::daemon {
namespace {

constexpr std::int64_t kNsPerS = 1'000'000'000;
constexpr std::int64_t kHeartbeatNs =
    100'000'000;  // the loop wakes at least every 100 ms (watchdog, re-open)
constexpr std::uint64_t kWarmupCycles = 1000;
constexpr int kEpollEvents = 4;

std::int64_t monotonicNs() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);  // vDSO: no system call
  return ts.tv_sec * kNsPerS + ts.tv_nsec;
}

std::int64_t realtimeUs() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return ts.tv_sec * 1'000'000 + ts.tv_nsec / 1000;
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
  for (int fd : {epoll_fd_, timer_fd_, event_fd_}) {
    if (fd >= 0) ::close(fd);
  }
}

bool Loop::init(std::string& error) {
  epoll_fd_ = ::epoll_create1(EPOLL_CLOEXEC);
  timer_fd_ = ::timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC);
  event_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (epoll_fd_ < 0 || timer_fd_ < 0 || event_fd_ < 0) {
    error = std::string("epoll/timerfd/eventfd: ") + std::strerror(errno);
    return false;
  }
  socket_fd_ = parts_.socket.fd();
  for (int fd : {socket_fd_, timer_fd_, event_fd_}) {
    epoll_event ev{};
    ev.events = EPOLLIN;
    ev.data.fd = fd;
    if (::epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, fd, &ev) != 0) {
      error = std::string("epoll_ctl: ") + std::strerror(errno);
      return false;
    }
  }
  engine_.setEstimator(parts_.estimators.inUse());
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

void Loop::armTimer(std::int64_t deadline_ns) noexcept {
  // Only when the wake-up must come earlier than the one already set: an earlier expiry than needed is a
  // harmless extra wake-up (the loop re-arms), and this keeps timerfd_settime out of most cycles.
  if (armed_ns_ != 0 && armed_ns_ <= deadline_ns) return;
  itimerspec spec{};
  spec.it_value.tv_sec = deadline_ns / kNsPerS;
  spec.it_value.tv_nsec = deadline_ns % kNsPerS;
  if (::timerfd_settime(timer_fd_, TFD_TIMER_ABSTIME, &spec, nullptr) == 0) armed_ns_ = deadline_ns;
}

void Loop::sendOutbox(std::int64_t start_ns) noexcept {
  rt::Outbox& out = engine_.outbox();
  // Latency field: from the cycle's last motor frame to now, just before the frames leave.
  const std::int64_t now_us = realtimeUs();
  const double latency_us =
      out.last_frame_kernel_us > 0 ? static_cast<double>(now_us - out.last_frame_kernel_us) : 0.0;
  for (drv::CanFrame& frame : out.frames) {
    engine_.codec().setForceLatency(frame, latency_us);
    if (drv::rt::send(parts_.socket, frame) == drv::CanStatus::kOk) {
      ++io_.frames_tx;
    } else {
      ++io_.tx_dropped;
    }
    drv::CanFrame sent = frame;
    sent.time_us = now_us;
    parts_.recorder.push(sent);
  }
  const std::int64_t end_ns = monotonicNs();
  parts_.compute.record((end_ns - start_ns) / 1000);
  if (out.last_frame_kernel_us > 0) parts_.latency.record(realtimeUs() - out.last_frame_kernel_us);
  if (engine_.onSent(end_ns) == rt::SendVerdict::kOverrunBurst) {
    dump_request_.store(static_cast<std::uint8_t>(DumpReason::kOverruns), std::memory_order_release);
  }
  if (engine_.counters().cycles == kWarmupCycles) faults_at_warmup_ = threadMinorFaults();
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
      const std::int64_t start_ns = monotonicNs();
      if (engine_.onFrame(rx_[i], now_ns) != rt::CycleEvent::kNone) sendOutbox(start_ns);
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
  parts_.status.publish(snap);
}

void Loop::linkDown() noexcept {
  if (link_down_) return;
  link_down_ = true;
  // bind() succeeds on an interface that is still down and the socket then reports ENETDOWN at once: the
  // same outage, retried at every heartbeat, not a new one.
  if (!reopen_unconfirmed_) ++io_.link_downs;
  // Stop polling the dead socket (it would report EPOLLERR at every wake-up); the heartbeat retries.
  ::epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, socket_fd_, nullptr);
}

void Loop::tryReopen() noexcept {
  // Between cycles only (nothing is pending while the link is down). reopen() does not allocate.
  if (parts_.socket.reopen() != drv::CanStatus::kOk) return;
  socket_fd_ = parts_.socket.fd();
  epoll_event ev{};
  ev.events = EPOLLIN;
  ev.data.fd = socket_fd_;
  if (::epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, socket_fd_, &ev) != 0) return;
  link_down_ = false;
  reopen_unconfirmed_ = true;  // counted once a drain shows the interface is up
  engine_.resetAssembly();
}

std::uint64_t Loop::run() {
  std::array<epoll_event, kEpollEvents> events{};
  next_heartbeat_ns_ = monotonicNs() + heartbeat_ns_;
  while (!stop_.load(std::memory_order_acquire)) {
    armTimer(std::min(engine_.nextDeadlineNs(), next_heartbeat_ns_));
    const int n = ::epoll_wait(epoll_fd_, events.data(), kEpollEvents, -1);
    ++io_.wakeups;
    const std::int64_t now_ns = monotonicNs();
    for (int i = 0; i < n; ++i) {
      const int fd = events[static_cast<std::size_t>(i)].data.fd;
      std::uint64_t ticks = 0;
      if (fd == timer_fd_) {
        [[maybe_unused]] const ssize_t r = ::read(timer_fd_, &ticks, sizeof(ticks));
        armed_ns_ = 0;  // expired: must be armed again
      } else if (fd == event_fd_) {
        [[maybe_unused]] const ssize_t r = ::read(event_fd_, &ticks, sizeof(ticks));
      }
    }
    if (link_down_) {
      if (now_ns >= next_heartbeat_ns_ - heartbeat_ns_ / 2) tryReopen();
    } else {
      drainSocket(now_ns);
    }
    const std::int64_t after_ns = monotonicNs();
    // One cycle per call; more are done at once when a newer cycle completes and overtakes older ones.
    while (engine_.onTick(after_ns) != rt::CycleEvent::kNone) sendOutbox(after_ns);
    if (after_ns >= next_heartbeat_ns_) {
      next_heartbeat_ns_ = after_ns + heartbeat_ns_;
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
