// SPDX-License-Identifier: MIT
#pragma once
// A raw SocketCAN socket bound to one interface: non-blocking, classic frames. The only code in the project
// that touches CAN sockets lives in drivers/.
#include <linux/can.h>

#include <cstdint>
#include <string_view>

namespace gripforce::drv {

enum class CanStatus : std::uint8_t {
  kOk,
  kWouldBlock,    ///< nothing to read / no room to write right now
  kNoSuchDevice,  ///< interface name unknown to the kernel
  kNoCanSupport,  ///< the kernel refused to create an AF_CAN socket
  kIoError,       ///< any other system-call failure (errno kept in CanSocket::lastErrno())
};

[[nodiscard]] const char* toString(CanStatus status);

class CanSocket {
 public:
  CanSocket() = default;
  ~CanSocket();
  CanSocket(const CanSocket&) = delete;
  CanSocket& operator=(const CanSocket&) = delete;
  CanSocket(CanSocket&& other) noexcept;
  CanSocket& operator=(CanSocket&& other) noexcept;

  /// Open a CAN_RAW socket, bind it to `interface` (e.g. "vcan0") and make it non-blocking.
  [[nodiscard]] CanStatus open(std::string_view interface);
  void close();

  /// Read one frame without blocking.
  [[nodiscard]] CanStatus read(can_frame& frame);
  /// Write one frame without blocking.
  [[nodiscard]] CanStatus write(const can_frame& frame);

  [[nodiscard]] int fd() const { return fd_; }
  [[nodiscard]] bool isOpen() const { return fd_ >= 0; }
  [[nodiscard]] int lastErrno() const { return last_errno_; }

 private:
  int fd_ = -1;
  int last_errno_ = 0;
};

}  // namespace gripforce::drv
