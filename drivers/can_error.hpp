// SPDX-License-Identifier: MIT
#pragma once
// SocketCAN error frames (<linux/can/error.h>): a pure decoder and a tracker that turns them into counters,
// one-shot events and the controller's fault-confinement state. No I/O, no allocation: rt-safe.
//
// An error frame has CAN_ERR_FLAG in its ID; the low ID bits say which classes are present and the 8 data
// bytes give details:  data[0] lost-arbitration bit, data[1] controller status (overflow, warning, passive,
// back to active), data[2..3] protocol violation type/location, data[4] transceiver, data[6..7] TX/RX error
// counters (valid when CAN_ERR_CNT is set, Linux >= 6.2; many drivers fill them without the flag).
#include <linux/can/error.h>

#include <atomic>
#include <cstddef>
#include <cstdint>

#include "drivers/can_frame.hpp"

namespace gripforce::drv {

/// One bit per thing an error frame can report; an error frame may carry several.
namespace can_event {
inline constexpr std::uint32_t kBusOff = 1u << 0;           ///< controller went bus-off: it sends nothing
inline constexpr std::uint32_t kRestarted = 1u << 1;        ///< controller restarted after bus-off
inline constexpr std::uint32_t kErrorPassive = 1u << 2;     ///< RX or TX error counter >= 128
inline constexpr std::uint32_t kErrorWarning = 1u << 3;     ///< RX or TX error counter >= 96
inline constexpr std::uint32_t kErrorActive = 1u << 4;      ///< recovered to error-active
inline constexpr std::uint32_t kRxOverflow = 1u << 5;       ///< controller RX buffer overflow: frames lost
inline constexpr std::uint32_t kTxOverflow = 1u << 6;       ///< controller TX buffer overflow: frames lost
inline constexpr std::uint32_t kTxTimeout = 1u << 7;        ///< TX timeout reported by the netdevice driver
inline constexpr std::uint32_t kLostArbitration = 1u << 8;  ///< lost arbitration
inline constexpr std::uint32_t kProtocol = 1u << 9;         ///< protocol violation (bit, form, stuff, CRC…)
inline constexpr std::uint32_t kTransceiver = 1u << 10;     ///< transceiver fault (wiring, shorts)
inline constexpr std::uint32_t kNoAck = 1u << 11;     ///< no ACK on transmission: nobody else on the bus
inline constexpr std::uint32_t kBusError = 1u << 12;  ///< generic bus error (may flood)
inline constexpr std::size_t kCount = 13;
/// A short name ("bus-off", "rx-overflow", …) of one event bit; "?" for anything else.
[[nodiscard]] const char* name(std::uint32_t event);
}  // namespace can_event

/// The controller's fault-confinement state as error frames (or libsocketcan) report it.
enum class CanBusState : std::uint8_t {
  kUnknown,       ///< nothing reported yet (always so on vcan)
  kErrorActive,   ///< normal
  kErrorWarning,  ///< an error counter reached 96
  kErrorPassive,  ///< an error counter reached 128: may not send active error flags
  kBusOff,        ///< TX error counter passed 255: the controller is off the bus until restarted
};
[[nodiscard]] const char* toString(CanBusState state);

/// What one error frame says.
struct CanErrorFrameInfo {
  std::uint32_t events = 0;               ///< can_event bits
  std::uint8_t controller = 0;            ///< data[1] CAN_ERR_CRTL_* bits
  std::uint8_t protocol_type = 0;         ///< data[2] CAN_ERR_PROT_* bits
  std::uint8_t protocol_location = 0;     ///< data[3] CAN_ERR_PROT_LOC_*
  std::uint8_t transceiver = 0;           ///< data[4] CAN_ERR_TRX_*
  std::uint8_t lost_arbitration_bit = 0;  ///< data[0] bit number where arbitration was lost (0 = unknown)
  bool counters_valid = false;            ///< tx/rx_error_count meaningful: CAN_ERR_CNT set or either nonzero
  std::uint8_t tx_error_count = 0;        ///< data[6] TX error counter
  std::uint8_t rx_error_count = 0;        ///< data[7] RX error counter
};

/// Decodes an error frame; a frame without CAN_ERR_FLAG decodes to no events.
[[nodiscard]] CanErrorFrameInfo decodeErrorFrame(const CanFrame& frame) noexcept;

/// How many times each event was seen (a multi-class frame counts in each class).
struct CanErrorCounters {
  std::uint64_t error_frames = 0;  ///< error frames received
  std::uint64_t bus_off = 0;
  std::uint64_t restarted = 0;
  std::uint64_t error_passive = 0;
  std::uint64_t error_warning = 0;
  std::uint64_t error_active = 0;
  std::uint64_t rx_overflow = 0;
  std::uint64_t tx_overflow = 0;
  std::uint64_t tx_timeout = 0;
  std::uint64_t lost_arbitration = 0;
  std::uint64_t protocol = 0;
  std::uint64_t transceiver = 0;
  std::uint64_t no_ack = 0;
  std::uint64_t bus_error = 0;
};

/// Accumulates decoded error frames: counters, the latest state, and events not yet taken by the supervisor.
/// record() belongs to the thread that reads the socket. state(), pendingEvents() and takeEvents() may be
/// called from any other thread (atomics: a supervisor can watch the bus while the RT thread records);
/// counters() and last() only from the recording thread.
class CanErrorTracker {
 public:
  CanErrorTracker() = default;
  CanErrorTracker(const CanErrorTracker& other) noexcept { *this = other; }
  CanErrorTracker& operator=(const CanErrorTracker& other) noexcept {
    counters_ = other.counters_;
    last_ = other.last_;
    pending_.store(other.pending_.load(std::memory_order_relaxed), std::memory_order_relaxed);
    state_.store(other.state_.load(std::memory_order_relaxed), std::memory_order_relaxed);
    return *this;
  }

  /// rt: record one error frame (ignored if it is not one).
  void record(const CanFrame& frame) noexcept {
    if (frame.isError()) record(decodeErrorFrame(frame));
  }
  void record(const CanErrorFrameInfo& info) noexcept;
  /// The events seen since the last call, then cleared (any thread).
  [[nodiscard]] std::uint32_t takeEvents() noexcept {
    return pending_.exchange(0, std::memory_order_acq_rel);
  }
  [[nodiscard]] std::uint32_t pendingEvents() const noexcept {
    return pending_.load(std::memory_order_acquire);
  }
  [[nodiscard]] CanBusState state() const noexcept { return state_.load(std::memory_order_acquire); }
  [[nodiscard]] const CanErrorCounters& counters() const noexcept { return counters_; }
  [[nodiscard]] const CanErrorFrameInfo& last() const noexcept { return last_; }
  /// Forget the state (e.g. after the interface was re-opened); counters are kept.
  void resetState() noexcept { state_.store(CanBusState::kUnknown, std::memory_order_release); }

 private:
  CanErrorCounters counters_{};
  CanErrorFrameInfo last_{};
  std::atomic<std::uint32_t> pending_{0};
  std::atomic<CanBusState> state_{CanBusState::kUnknown};
  static_assert(std::atomic<std::uint32_t>::is_always_lock_free &&
                    std::atomic<CanBusState>::is_always_lock_free,
                "the RT thread must never take a lock");
};

/// Writes the names of the event bits, comma-separated, into buf (NUL-terminated); returns the length.
/// "none" for 0. No allocation.
std::size_t describeEvents(std::uint32_t events, char* buf, std::size_t cap);

}  // namespace gripforce::drv
