// SPDX-License-Identifier: MIT
#include "drivers/can_socket.hpp"

#include <fcntl.h>
#include <linux/sock_diag.h>
#include <net/if.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <utility>

namespace gripforce::drv {
namespace {

bool isFdLength(std::size_t n) {
  return n <= 8 || n == 12 || n == 16 || n == 20 || n == 24 || n == 32 || n == 48 || n == 64;
}

bool isLinkGone(int err) { return err == ENETDOWN || err == ENODEV || err == ENXIO; }

// The kernel's frame to ours. len is clamped: a driver bug must not make us read past data[].
void toCanFrame(const canfd_frame& in, bool fd, CanFrame& out) {
  out.id = in.can_id;
  out.is_fd = fd;
  const std::size_t max_len = fd ? CANFD_MAX_DLEN : CAN_MAX_DLEN;
  out.len = static_cast<std::uint8_t>(std::min<std::size_t>(in.len, max_len));
  out.fd_flags = fd ? in.flags : 0;
  std::memcpy(out.data.data(), in.data, out.len);
  std::fill(out.data.begin() + out.len, out.data.end(), 0);
}

}  // namespace

const char* toString(CanStatus status) {
  switch (status) {
    case CanStatus::kOk:
      return "ok";
    case CanStatus::kWouldBlock:
      return "would block";
    case CanStatus::kNoSuchDevice:
      return "no such CAN interface";
    case CanStatus::kNoCanSupport:
      return "kernel has no CAN support (socket(AF_CAN) failed)";
    case CanStatus::kNetDown:
      return "CAN interface is down";
    case CanStatus::kInvalidArgument:
      return "invalid argument";
    case CanStatus::kClosed:
      return "socket not open";
    case CanStatus::kIoError:
      return "I/O error";
  }
  return "?";
}

bool isValidRxId(canid_t id) {
  if ((id & CAN_EFF_FLAG) != 0) return (id & ~(CAN_EFF_FLAG | CAN_EFF_MASK)) == 0;
  return id <= CAN_SFF_MASK;
}

can_filter exactIdFilter(canid_t id) {
  can_filter f{};
  if ((id & CAN_EFF_FLAG) != 0) {
    f.can_id = CAN_EFF_FLAG | (id & CAN_EFF_MASK);
    f.can_mask = CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_EFF_MASK;
  } else {
    f.can_id = id & CAN_SFF_MASK;
    f.can_mask = CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_SFF_MASK;
  }
  return f;
}

CanSocket::~CanSocket() { close(); }

CanSocket::CanSocket(CanSocket&& other) noexcept
    : fd_(std::exchange(other.fd_, -1)),
      ifindex_(std::exchange(other.ifindex_, 0)),
      last_errno_(other.last_errno_),
      last_call_(other.last_call_),
      configured_(other.configured_),
      config_(std::move(other.config_)),
      filters_(std::move(other.filters_)),
      stats_(other.stats_),
      socket_drops_(other.socket_drops_),
      errors_(other.errors_) {}

CanSocket& CanSocket::operator=(CanSocket&& other) noexcept {
  if (this != &other) {
    close();
    fd_ = std::exchange(other.fd_, -1);
    ifindex_ = std::exchange(other.ifindex_, 0);
    last_errno_ = other.last_errno_;
    last_call_ = other.last_call_;
    configured_ = other.configured_;
    config_ = std::move(other.config_);
    filters_ = std::move(other.filters_);
    stats_ = other.stats_;
    socket_drops_ = other.socket_drops_;
    errors_ = other.errors_;
  }
  return *this;
}

std::string CanSocket::describeLastError() const {
  std::string text = last_call_;
  if (last_errno_ != 0) {
    text += ": ";
    text += std::strerror(last_errno_);
  }
  return text;
}

CanStatus CanSocket::open(std::string_view interface) {
  CanSocketConfig config;
  config.interface = std::string(interface);
  config.accept_all_ids = true;
  return open(config);
}

CanStatus CanSocket::open(const CanSocketConfig& config) {
  close();
  configured_ = false;
  stats_ = {};
  errors_ = {};
  last_errno_ = 0;
  if (config.interface.empty() || config.interface.size() >= IFNAMSIZ) {
    last_call_ = "interface name (1..15 characters)";
    return CanStatus::kNoSuchDevice;
  }
  if (!config.accept_all_ids) {
    if (config.rx_ids.size() > kMaxRxIds) {
      last_call_ = "rx_ids: more than 512 IDs (CAN_RAW_FILTER_MAX)";
      return CanStatus::kInvalidArgument;
    }
    for (canid_t id : config.rx_ids) {
      if (!isValidRxId(id)) {
        last_call_ = "rx_ids: an ID is neither 11-bit nor CAN_EFF_FLAG | 29-bit";
        return CanStatus::kInvalidArgument;
      }
    }
  }
  config_ = config;
  configured_ = true;
  filters_.clear();
  if (!config_.accept_all_ids) {
    filters_.reserve(config_.rx_ids.size());
    for (canid_t id : config_.rx_ids) filters_.push_back(exactIdFilter(id));
  }
  return openConfigured();
}

CanStatus CanSocket::reopen() {
  if (!configured_) {
    last_call_ = "reopen() before a successful configuration by open()";
    return CanStatus::kClosed;
  }
  close();
  const CanStatus status = openConfigured();
  if (status == CanStatus::kOk) ++stats_.reopens;
  errors_.resetState();
  return status;
}

CanStatus CanSocket::failOpen(int fd, const char* call, CanStatus status) {
  last_errno_ = errno;
  last_call_ = call;
  if (fd >= 0) ::close(fd);
  return status;
}

CanStatus CanSocket::openConfigured() {
  char name[IFNAMSIZ] = {};
  std::memcpy(name, config_.interface.data(), config_.interface.size());

  const int fd = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (fd < 0) return failOpen(-1, "socket(PF_CAN, SOCK_RAW, CAN_RAW)", CanStatus::kNoCanSupport);
  const unsigned index = ::if_nametoindex(name);
  if (index == 0) return failOpen(fd, "if_nametoindex", CanStatus::kNoSuchDevice);

  const auto setInt = [fd](int level, int option, int value) {
    return ::setsockopt(fd, level, option, &value, sizeof(value)) == 0;
  };
  // Filters before bind, so no foreign frame is ever queued.
  if (!config_.accept_all_ids) {
    const auto bytes = static_cast<socklen_t>(filters_.size() * sizeof(can_filter));
    if (::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, filters_.empty() ? nullptr : filters_.data(), bytes) !=
        0)
      return failOpen(fd, "setsockopt(CAN_RAW_FILTER)", CanStatus::kIoError);
  }
  const can_err_mask_t err_mask = config_.error_frames ? (config_.error_mask & CAN_ERR_MASK) : 0;
  if (::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof(err_mask)) != 0)
    return failOpen(fd, "setsockopt(CAN_RAW_ERR_FILTER)", CanStatus::kIoError);
  if (config_.fd_frames && !setInt(SOL_CAN_RAW, CAN_RAW_FD_FRAMES, 1))
    return failOpen(fd, "setsockopt(CAN_RAW_FD_FRAMES)", CanStatus::kIoError);
  if (!setInt(SOL_CAN_RAW, CAN_RAW_LOOPBACK, config_.loopback ? 1 : 0))
    return failOpen(fd, "setsockopt(CAN_RAW_LOOPBACK)", CanStatus::kIoError);
  if (config_.receive_own && !setInt(SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, 1))
    return failOpen(fd, "setsockopt(CAN_RAW_RECV_OWN_MSGS)", CanStatus::kIoError);
  if (!setInt(SOL_SOCKET, SO_TIMESTAMPNS, 1))
    return failOpen(fd, "setsockopt(SO_TIMESTAMPNS)", CanStatus::kIoError);
  if (!setInt(SOL_SOCKET, SO_RXQ_OVFL, 1))
    return failOpen(fd, "setsockopt(SO_RXQ_OVFL)", CanStatus::kIoError);
  if (config_.rcvbuf_bytes > 0 && !setInt(SOL_SOCKET, SO_RCVBUF, config_.rcvbuf_bytes))
    return failOpen(fd, "setsockopt(SO_RCVBUF)", CanStatus::kIoError);

  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = static_cast<int>(index);
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr)) != 0)
    return failOpen(fd, "bind", errno == ENODEV ? CanStatus::kNoSuchDevice : CanStatus::kIoError);
  fd_ = fd;
  ifindex_ = static_cast<int>(index);
  socket_drops_ = 0;
  last_errno_ = 0;
  last_call_ = "";
  return CanStatus::kOk;
}

void CanSocket::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  ifindex_ = 0;
}

bool CanSocket::syncKernelDrops() noexcept {
  if (fd_ < 0) return false;
  std::array<std::uint32_t, SK_MEMINFO_VARS> info{};
  socklen_t len = sizeof(info);
  ++stats_.syscalls;
  if (::getsockopt(fd_, SOL_SOCKET, SO_MEMINFO, info.data(), &len) != 0 ||
      len < sizeof(std::uint32_t) * (SK_MEMINFO_DROPS + 1))
    return false;
  noteSocketDrops(info[SK_MEMINFO_DROPS]);
  return true;
}

void CanSocket::noteSocketDrops(std::uint32_t drops) noexcept {
  // Both SO_RXQ_OVFL and SO_MEMINFO report the socket's running total (sk_drops).
  if (drops > socket_drops_) {
    stats_.rx_kernel_drops += drops - socket_drops_;
    socket_drops_ = drops;
  }
}

CanStatus CanSocket::read(CanFrame& frame) noexcept {
  std::size_t count = 0;
  return rt::receive(*this, std::span<CanFrame>(&frame, 1), count);
}

std::size_t CanSocket::prepareTx(const CanFrame& frame, canfd_frame& buf) noexcept {
  buf = canfd_frame{};
  std::size_t mtu = CAN_MTU;
  if (frame.is_fd) {
    if (!config_.fd_frames || !isFdLength(frame.len) || frame.isRemote() || frame.isError()) {
      ++stats_.tx_invalid;
      return 0;
    }
    mtu = CANFD_MTU;
    buf.flags = frame.fd_flags;
  } else if (frame.len > CAN_MAX_DLEN) {
    ++stats_.tx_invalid;
    return 0;
  }
  buf.can_id = frame.id;
  buf.len = frame.len;
  if (!frame.isRemote()) std::memcpy(buf.data, frame.data.data(), frame.len);
  return mtu;
}

CanStatus CanSocket::noteTxError(int err) noexcept {
  last_errno_ = err;
  last_call_ = "sendmmsg";
  if (err == EAGAIN || err == EWOULDBLOCK) {
    ++stats_.tx_dropped_again;
    return CanStatus::kWouldBlock;
  }
  if (err == ENOBUFS) {
    ++stats_.tx_dropped_nobufs;
    return CanStatus::kWouldBlock;
  }
  ++stats_.tx_failures;
  return isLinkGone(err) ? CanStatus::kNetDown : CanStatus::kIoError;
}

namespace rt {

CanStatus receive(CanSocket& s, std::span<CanFrame> out, std::size_t& count) noexcept {
  count = 0;
  if (s.fd_ < 0) return CanStatus::kClosed;
  while (count < out.size()) {
    // Ask for no more than fits, so nothing is read that we would have to drop.
    const std::size_t want = std::min(CanSocket::kBatch, out.size() - count);
    for (std::size_t i = 0; i < want; ++i) {
      s.iov_[i].iov_base = &s.rx_[i].frame;
      s.iov_[i].iov_len = sizeof(canfd_frame);
      msghdr& h = s.msgs_[i].msg_hdr;
      h.msg_name = nullptr;
      h.msg_namelen = 0;
      h.msg_iov = &s.iov_[i];
      h.msg_iovlen = 1;
      h.msg_control = s.rx_[i].control.data();
      h.msg_controllen = s.rx_[i].control.size();
      h.msg_flags = 0;
      s.msgs_[i].msg_len = 0;
    }
    ++s.stats_.syscalls;
    const int got = ::recvmmsg(s.fd_, s.msgs_.data(), static_cast<unsigned>(want), MSG_DONTWAIT, nullptr);
    if (got < 0) {
      const int err = errno;
      if (err == EAGAIN || err == EWOULDBLOCK) break;
      if (err == EINTR) continue;
      ++s.stats_.rx_failures;
      s.last_errno_ = err;
      s.last_call_ = "recvmmsg";
      // The kernel hands a socket error out once: report it now, with the frames already read (count).
      return isLinkGone(err) ? CanStatus::kNetDown : CanStatus::kIoError;
    }
    for (int i = 0; i < got; ++i) {
      mmsghdr& m = s.msgs_[static_cast<std::size_t>(i)];
      const canfd_frame& kf = s.rx_[static_cast<std::size_t>(i)].frame;
      bool fd_frame = false;
      if (m.msg_len == CAN_MTU) {
        fd_frame = false;
      } else if (m.msg_len == CANFD_MTU) {
        fd_frame = true;
      } else {
        ++s.stats_.rx_malformed;
        continue;
      }
      std::int64_t time_us = 0;
      bool stamped = false;
      msghdr* hdr = &m.msg_hdr;
      for (cmsghdr* c = CMSG_FIRSTHDR(hdr); c != nullptr; c = CMSG_NXTHDR(hdr, c)) {
        if (c->cmsg_level != SOL_SOCKET) continue;
        if (c->cmsg_type == SCM_TIMESTAMPNS) {
          timespec ts{};
          std::memcpy(&ts, CMSG_DATA(c), sizeof(ts));
          time_us = static_cast<std::int64_t>(ts.tv_sec) * 1000000 + ts.tv_nsec / 1000;
          stamped = true;
        } else if (c->cmsg_type == SO_RXQ_OVFL) {
          std::uint32_t drops = 0;
          std::memcpy(&drops, CMSG_DATA(c), sizeof(drops));
          s.noteSocketDrops(drops);  // the running total when this frame was queued
        }
      }
      if (!stamped) ++s.stats_.rx_no_timestamp;
      const bool is_error = (kf.can_id & CAN_ERR_FLAG) != 0;
      if (is_error) {
        CanFrame err;
        toCanFrame(kf, false, err);
        err.time_us = time_us;
        ++s.stats_.rx_error_frames;
        s.errors_.record(err);
        if (!s.config_.deliver_error_frames) continue;
      }
      CanFrame& f = out[count++];
      toCanFrame(kf, fd_frame, f);
      f.time_us = time_us;
      ++s.stats_.rx_frames;
      if (fd_frame) ++s.stats_.rx_fd_frames;
    }
    if (static_cast<std::size_t>(got) < want) break;  // the queue is empty
  }
  return count > 0 ? CanStatus::kOk : CanStatus::kWouldBlock;
}

CanStatus send(CanSocket& s, const CanFrame& frame) noexcept {
  std::size_t sent = 0;
  return sendBatch(s, std::span<const CanFrame>(&frame, 1), sent);
}

CanStatus sendBatch(CanSocket& s, std::span<const CanFrame> frames, std::size_t& sent) noexcept {
  sent = 0;
  if (s.fd_ < 0) return CanStatus::kClosed;
  CanStatus status = CanStatus::kOk;
  std::size_t next = 0;  // frames[0, next) are handled: sent, or refused and counted
  while (next < frames.size()) {
    // Build up to kTxBatch kernel frames; a frame this socket cannot send is refused without a system call.
    std::size_t want = 0;
    while (next < frames.size() && want < CanSocket::kTxBatch) {
      const std::size_t mtu = s.prepareTx(frames[next], s.tx_[want]);
      if (mtu == 0) {
        status = CanStatus::kInvalidArgument;
        ++next;
        continue;
      }
      s.tx_iov_[want].iov_base = &s.tx_[want];
      s.tx_iov_[want].iov_len = mtu;
      msghdr& h = s.tx_msgs_[want].msg_hdr;
      h = msghdr{};
      h.msg_iov = &s.tx_iov_[want];
      h.msg_iovlen = 1;
      s.tx_msgs_[want].msg_len = 0;
      ++want;
      ++next;
    }
    std::size_t done = 0;  // of the want built
    while (done < want) {
      ++s.stats_.syscalls;
      const int n = ::sendmmsg(s.fd_, &s.tx_msgs_[done], static_cast<unsigned>(want - done), MSG_DONTWAIT);
      if (n > 0) {
        for (int i = 0; i < n; ++i) {
          // A CAN frame is sent whole or not at all; a short count would be a kernel bug, counted as a
          // failure.
          if (s.tx_msgs_[done].msg_len == s.tx_iov_[done].iov_len) {
            ++s.stats_.tx_frames;
            ++sent;
          } else {
            ++s.stats_.tx_failures;
            status = CanStatus::kIoError;
          }
          ++done;
        }
        continue;
      }
      const int err = n < 0 ? errno : EIO;
      if (err == EINTR) continue;
      // The frame at `done` failed: count it as send() always did, and go on with the rest (each frame is
      // tried, as one send() per frame would).
      status = s.noteTxError(err);
      ++done;
    }
  }
  return status;
}

}  // namespace rt
}  // namespace gripforce::drv
