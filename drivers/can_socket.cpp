// SPDX-License-Identifier: MIT
#include "drivers/can_socket.hpp"

#include <fcntl.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <utility>

namespace gripforce::drv {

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
    case CanStatus::kIoError:
      return "I/O error";
  }
  return "?";
}

CanSocket::~CanSocket() { close(); }

CanSocket::CanSocket(CanSocket&& other) noexcept
    : fd_(std::exchange(other.fd_, -1)), last_errno_(other.last_errno_) {}

CanSocket& CanSocket::operator=(CanSocket&& other) noexcept {
  if (this != &other) {
    close();
    fd_ = std::exchange(other.fd_, -1);
    last_errno_ = other.last_errno_;
  }
  return *this;
}

CanStatus CanSocket::open(std::string_view interface) {
  close();
  char name[IFNAMSIZ] = {};
  if (interface.empty() || interface.size() >= IFNAMSIZ) return CanStatus::kNoSuchDevice;
  std::memcpy(name, interface.data(), interface.size());

  const int fd = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (fd < 0) {
    last_errno_ = errno;
    return CanStatus::kNoCanSupport;
  }
  const unsigned index = ::if_nametoindex(name);
  if (index == 0) {
    last_errno_ = errno;
    ::close(fd);
    return CanStatus::kNoSuchDevice;
  }
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = static_cast<int>(index);
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr)) != 0) {
    last_errno_ = errno;
    ::close(fd);
    return CanStatus::kIoError;
  }
  fd_ = fd;
  return CanStatus::kOk;
}

void CanSocket::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

CanStatus CanSocket::read(can_frame& frame) {
  const ssize_t n = ::read(fd_, &frame, sizeof(frame));
  if (n == static_cast<ssize_t>(sizeof(frame))) return CanStatus::kOk;
  if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return CanStatus::kWouldBlock;
  last_errno_ = n < 0 ? errno : EIO;
  return CanStatus::kIoError;
}

CanStatus CanSocket::write(const can_frame& frame) {
  const ssize_t n = ::write(fd_, &frame, sizeof(frame));
  if (n == static_cast<ssize_t>(sizeof(frame))) return CanStatus::kOk;
  if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == ENOBUFS)) return CanStatus::kWouldBlock;
  last_errno_ = n < 0 ? errno : EIO;
  return CanStatus::kIoError;
}

}  // namespace gripforce::drv
