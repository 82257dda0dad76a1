// SPDX-License-Identifier: MIT
#include "daemon/instance_lock.hpp"

#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstddef>
#include <cstring>

namespace gripforce::daemon {

InstanceLock::~InstanceLock() { release(); }

void InstanceLock::release() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

bool InstanceLock::acquire(const std::string& interface, std::string& error) {
  release();
  const std::string name = "gripforced-" + interface;
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (name.size() + 1 > sizeof(addr.sun_path)) {
    error = "instance lock: interface name too long";
    return false;
  }
  // sun_path[0] = '\0' makes the name abstract; its length is given by the address length, no terminator.
  std::memcpy(addr.sun_path + 1, name.data(), name.size());
  const auto len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + 1 + name.size());
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) {
    error = std::string("instance lock: socket(AF_UNIX): ") + std::strerror(errno);
    return false;
  }
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&addr), len) != 0) {
    const int err = errno;
    ::close(fd);
    error = err == EADDRINUSE ? "another gripforced already serves " + interface + " (abstract socket @" +
                                    name + " is bound)"
                              : "instance lock @" + name + ": bind: " + std::strerror(err);
    return false;
  }
  fd_ = fd;
  return true;
}

}  // namespace gripforce::daemon
