// SPDX-License-Identifier: MIT
#pragma once
// The project's one CAN frame container: classic or FD, with its receive (or log) timestamp.
// IDs keep the <linux/can.h> flag bits (CAN_EFF_FLAG, CAN_RTR_FLAG, CAN_ERR_FLAG) so nothing is lost.
#include <linux/can.h>

#include <array>
#include <cstdint>

namespace gripforce::drv {

struct CanFrame {
  canid_t id = 0;             ///< CAN ID with CAN_EFF/RTR/ERR flag bits as in <linux/can.h>
  std::uint8_t len = 0;       ///< payload length [bytes]: 0..8 classic, 0..64 FD
  std::uint8_t fd_flags = 0;  ///< CANFD_BRS / CANFD_ESI (FD frames only)
  bool is_fd = false;         ///< true for a CAN FD frame
  std::array<std::uint8_t, CANFD_MAX_DLEN> data{};  ///< payload; bytes past len are zero
  std::int64_t time_us = 0;  ///< kernel receive or log timestamp [µs since the Unix epoch]

  [[nodiscard]] bool isError() const { return (id & CAN_ERR_FLAG) != 0; }
  [[nodiscard]] bool isRemote() const { return (id & CAN_RTR_FLAG) != 0; }
  [[nodiscard]] bool isExtended() const { return (id & CAN_EFF_FLAG) != 0; }
  /// The 11- or 29-bit identifier without flag bits.
  [[nodiscard]] canid_t rawId() const { return isExtended() ? (id & CAN_EFF_MASK) : (id & CAN_SFF_MASK); }
};

}  // namespace gripforce::drv
