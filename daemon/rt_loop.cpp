// SPDX-License-Identifier: MIT
#include "daemon/rt_loop.hpp"

#include <sys/epoll.h>
#include <sys/eventfd.h>
#include <sys/resource.h>
#include <sys/timerfd.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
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

// Order matters for a lock-free hand-over. The loop publishes in_use_ before it clears offered_, so the other
// side, seeing no pending offer (acquire), also sees which estimator is in use and never loads into it.
bool EstimatorExchange::offer(est::Estimator* next) noexcept {
  est::Estimator* expected = nullptr;
  return offered_.compare_exchange_strong(expected, next, std::memory_order_acq_rel);
}

est::Estimator* EstimatorExchange::take() noexcept {
  est::Estimator* next = offered_.load(std::memory_order_acquire);
  if (next == nullptr) return nullptr;
  in_use_.store(next, std::memory_order_release);
  offered_.store(nullptr, std::memory_order_release);
  return next;
}

Loop::Loop(const DaemonConfig& config, Parts parts)
    : config_(config),
      parts_(parts),
      codec_(config.protocol),
      assembler_(
          static_cast<std::int64_t>(std::llround(config.loop.deadline_periods *
                                                 static_cast<double>(config.loop.control_period_us) * 1e3)),
          static_cast<std::int64_t>(std::llround(config.loop.resync_s * 1e9))),
      processor_(codec_, static_cast<double>(config.loop.control_period_us) * 1e-6),
      deadline_ns_(static_cast<std::int64_t>(std::llround(
          config.loop.deadline_periods * static_cast<double>(config.loop.control_period_us) * 1e3))),
      heartbeat_ns_(kHeartbeatNs) {}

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
  processor_.setEstimator(parts_.estimators.inUse());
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

void Loop::takeEstimator() noexcept {
  est::Estimator* next = parts_.estimators.take();
  if (next == nullptr) return;
  processor_.setEstimator(next);
  LoopCounters::bump(parts_.counters.model_swaps);
}

void Loop::emit(rt::CycleEvent event, const rt::MotorCycle& cycle) noexcept {
  const std::int64_t start_ns = monotonicNs();
  const est::CycleOutput& out = processor_.process(event, cycle, overran_previous_, 0.0, tx_);
  // Latency field: from the cycle's last motor frame to now, just before the frames leave.
  const std::int64_t now_us = realtimeUs();
  const double latency_us =
      cycle.last_frame_kernel_us > 0 ? static_cast<double>(now_us - cycle.last_frame_kernel_us) : 0.0;
  processor_.setLatency(tx_, latency_us);
  for (const auto& frame : tx_) {
    drv::CanFrame sent = frame;
    sent.time_us = now_us;
    const drv::CanStatus s = drv::rt::send(parts_.socket, frame);
    if (s == drv::CanStatus::kOk) {
      LoopCounters::bump(parts_.counters.frames_tx);
    } else {
      LoopCounters::bump(parts_.counters.tx_dropped);
    }
    parts_.recorder.push(sent);
  }
  const std::int64_t end_ns = monotonicNs();
  parts_.compute.record((end_ns - start_ns) / 1000);
  if (cycle.last_frame_kernel_us > 0) parts_.latency.record(realtimeUs() - cycle.last_frame_kernel_us);

  // Overrun: the output left after the cycle's deadline. The next cycle's frames carry bit5.
  overran_previous_ = end_ns > cycle.first_frame_ns + deadline_ns_;
  if (overran_previous_) {
    LoopCounters::bump(parts_.counters.overruns);
    if (end_ns - overrun_window_start_ns_ > kNsPerS) {
      overrun_window_start_ns_ = end_ns;
      overruns_this_second_ = 0;
    }
    if (++overruns_this_second_ == static_cast<std::uint64_t>(config_.recorder.overrun_burst)) {
      dump_request_.store(static_cast<std::uint8_t>(DumpReason::kOverruns), std::memory_order_release);
    }
  }
  for (const auto& j : out) {
    if ((j.flags & est::est_flags::kOutOfDistribution) != 0) {
      LoopCounters::bump(parts_.counters.out_of_distribution);
      break;
    }
  }
  LoopCounters::bump(parts_.counters.cycles);
  if (event == rt::CycleEvent::kComplete) {
    LoopCounters::bump(parts_.counters.complete);
  } else {
    LoopCounters::bump(parts_.counters.stale);
  }
  if (++cycles_ == kWarmupCycles) faults_at_warmup_ = threadMinorFaults();
  // A new estimator is taken only here, between cycles.
  takeEstimator();
}

void Loop::drainSocket(std::int64_t now_ns) noexcept {
  bool went_down = false;
  // Bounded: a socket that keeps reporting down with nothing queued ends the drain after a few calls.
  for (int down_reads = 0; down_reads < 4;) {
    std::size_t count = 0;
    const drv::CanStatus s = drv::rt::receive(parts_.socket, rx_, count);
    // Frames in rx_[0, count) are valid whatever the status: handle them before acting on it.
    LoopCounters::bump(parts_.counters.frames_rx, count);
    for (std::size_t i = 0; i < count; ++i) {
      const drv::CanFrame& frame = rx_[i];
      parts_.recorder.push(frame);
      drv::MotorFeedback motor;
      const drv::DecodeStatus d = codec_.decodeMotor(frame, motor);
      if (d != drv::DecodeStatus::kOk) {
        // Sensor and our own force IDs are not inputs; everything else the filter let through is counted.
        if (d != drv::DecodeStatus::kWrongKind) LoopCounters::bump(parts_.counters.frames_rejected);
        continue;
      }
      const rt::CycleEvent e = assembler_.add(motor, now_ns, frame.time_us, cycle_);
      if (e != rt::CycleEvent::kNone) emit(e, cycle_);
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
  if (went_down) linkDown();
  const std::uint32_t events = parts_.socket.errors().takeEvents();
  if ((events & drv::can_event::kBusOff) != 0) {
    LoopCounters::bump(parts_.counters.bus_off);
    if (config_.recorder.dump_on_fault) {
      dump_request_.store(static_cast<std::uint8_t>(DumpReason::kBusOff), std::memory_order_release);
    }
  }
}

void Loop::publishCounters() noexcept {
  const rt::AssemblerCounters& a = assembler_.counters();
  LoopCounters::set(parts_.counters.missed, a.missed_cycles);
  LoopCounters::set(parts_.counters.duplicates, a.duplicates);
  LoopCounters::set(parts_.counters.late, a.late);
  const drv::CanSocketStats& s = parts_.socket.stats();
  LoopCounters::set(parts_.counters.rx_dropped_kernel, s.rx_kernel_drops);
  LoopCounters::set(parts_.counters.error_frames, s.rx_error_frames);
}

void Loop::linkDown() noexcept {
  if (link_down_) return;
  link_down_ = true;
  LoopCounters::bump(parts_.counters.link_downs);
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
  LoopCounters::bump(parts_.counters.reopens);
  assembler_.reset();
}

std::uint64_t Loop::run() {
  std::array<epoll_event, kEpollEvents> events{};
  next_heartbeat_ns_ = monotonicNs() + heartbeat_ns_;
  while (!stop_.load(std::memory_order_acquire)) {
    armTimer(std::min(assembler_.nextDeadlineNs(), next_heartbeat_ns_));
    const int n = ::epoll_wait(epoll_fd_, events.data(), kEpollEvents, -1);
    LoopCounters::bump(parts_.counters.wakeups);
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
    if (assembler_.poll(after_ns, cycle_) != rt::CycleEvent::kNone) emit(rt::CycleEvent::kStale, cycle_);
    if (after_ns >= next_heartbeat_ns_) next_heartbeat_ns_ = after_ns + heartbeat_ns_;
    takeEstimator();
    publishCounters();
  }
  if (faults_at_warmup_ >= 0) faults_after_warmup_.store(threadMinorFaults() - faults_at_warmup_);
  return cycles_;
}

}  // namespace gripforce::daemon
