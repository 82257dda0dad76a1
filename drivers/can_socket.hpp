// SPDX-License-Identifier: MIT
#pragma once
// The SocketCAN raw driver: one CAN_RAW socket bound to one interface. The only code in the project that
// touches CAN sockets lives in drivers/.
//
//   open()/reopen()/close()   set-up, outside the loop (they may allocate; reopen() does not)
//   rt::receive(), rt::send() the real-time path: never block, never allocate, [[nodiscard]] status returns
//
// Receive: CAN_RAW_FILTER passes exactly the configured data-frame IDs; CAN_RAW_ERR_FILTER passes controller
// error frames, which are decoded into a CanErrorTracker (counters, events, bus state) and by default not
// handed to the caller. Every frame carries its kernel receive timestamp (SO_TIMESTAMPNS, CLOCK_REALTIME) in
// time_us, and the kernel's count of frames dropped on this socket's queue (SO_RXQ_OVFL) is kept in stats().
// One rt::receive() drains the queue with recvmmsg(MSG_DONTWAIT) in batches of kBatch into the caller's
// array. Send: sendmmsg(MSG_DONTWAIT), one call for a cycle's frames; a full queue (EAGAIN, ENOBUFS) drops
// the frame and counts it; the loop goes on. CAN FD (CAN_RAW_FD_FRAMES) is optional; with it on, classic
// frames are still received and sent as classic.
#include <linux/can.h>
#include <linux/can/raw.h>
#include <sys/socket.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <ctime>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "drivers/can_error.hpp"
#include "drivers/can_frame.hpp"

namespace gripforce::drv {

enum class CanStatus : std::uint8_t {
  kOk,
  kWouldBlock,       ///< nothing to read / no room to write right now (a write is then dropped and counted)
  kNoSuchDevice,     ///< interface name unknown to the kernel
  kNoCanSupport,     ///< the kernel refused to create an AF_CAN socket
  kNetDown,          ///< the interface went down or away (ENETDOWN, ENODEV, ENXIO): the link monitor re-opens
  kInvalidArgument,  ///< bad configuration or a frame this socket cannot send (e.g. FD when FD is off)
  kClosed,           ///< the socket is not open
  kIoError,          ///< any other system-call failure (errno in CanSocket::lastErrno())
};

[[nodiscard]] const char* toString(CanStatus status);

/// Most filters CAN_RAW_FILTER accepts (CAN_RAW_FILTER_MAX in the kernel).
inline constexpr std::size_t kMaxRxIds = 512;

/// The driver's configuration: one struct, defaults for the daemon.
struct CanSocketConfig {
  std::string interface = "can0";  ///< SocketCAN interface name (e.g. "can0", "vcan0")
  std::vector<canid_t> rx_ids{};  ///< data-frame IDs received, exactly; CAN_EFF_FLAG marks a 29-bit ID. Empty
                                  ///< = no data frames (a send-only socket) unless accept_all_ids
  bool accept_all_ids = false;    ///< receive every data frame (recorders, tools): rx_ids is ignored
  bool error_frames = true;       ///< CAN_RAW_ERR_FILTER on: receive and decode controller error frames
  can_err_mask_t error_mask = CAN_ERR_MASK;  ///< which error classes (CAN_ERR_BUSOFF, …) the kernel passes
  bool deliver_error_frames = false;         ///< also hand error frames to the caller (e.g. to log them)
  bool fd_frames = false;                    ///< CAN_RAW_FD_FRAMES: also receive and send CAN FD frames
  bool loopback = true;      ///< CAN_RAW_LOOPBACK: other local sockets (candump) see what we send
  bool receive_own = false;  ///< CAN_RAW_RECV_OWN_MSGS: this socket also receives what it sent
  int rcvbuf_bytes = 0;      ///< SO_RCVBUF request [bytes]; 0 keeps the kernel default
};

/// Counters since open() (reopen() keeps them; they describe the driver's life, not one socket's).
struct CanSocketStats {
  std::uint64_t rx_frames = 0;          ///< frames handed to the caller
  std::uint64_t rx_fd_frames = 0;       ///< of which CAN FD
  std::uint64_t rx_error_frames = 0;    ///< error frames received and decoded
  std::uint64_t rx_kernel_drops = 0;    ///< frames the kernel dropped because this socket's queue was full
                                        ///< (SO_RXQ_OVFL, summed over re-opens)
  std::uint64_t rx_malformed = 0;       ///< reads of neither CAN_MTU nor CANFD_MTU bytes (discarded)
  std::uint64_t rx_no_timestamp = 0;    ///< frames without a kernel timestamp (time_us = 0)
  std::uint64_t rx_failures = 0;        ///< receive calls that failed (other than EAGAIN)
  std::uint64_t tx_frames = 0;          ///< frames accepted by the kernel
  std::uint64_t tx_dropped_again = 0;   ///< sends dropped on EAGAIN (socket send buffer full)
  std::uint64_t tx_dropped_nobufs = 0;  ///< sends dropped on ENOBUFS (device TX queue full)
  std::uint64_t tx_invalid = 0;         ///< frames refused before the system call (bad length, FD off)
  std::uint64_t tx_failures = 0;        ///< sends failed otherwise (interface down, …)
  std::uint64_t syscalls = 0;           ///< system calls made by rt::receive/send/sendBatch and
                                        ///< syncKernelDrops() (the loop's share: docs/performance.md)
  std::uint64_t reopens = 0;            ///< successful reopen() calls
};

class CanSocket;

namespace rt {
/// Drains up to out.size() frames without blocking. count = frames written to out; they are valid whatever
/// the status. kOk if count > 0 and no error, kWouldBlock if the queue was empty, kNetDown if the interface
/// went down or away, kClosed, kIoError. The kernel reports a down once, before the frames still queued:
/// after kNetDown, call receive() again until kWouldBlock to get them (reopen() would discard them).
[[nodiscard]] CanStatus receive(CanSocket& socket, std::span<CanFrame> out, std::size_t& count) noexcept;
/// Sends one frame without blocking. kWouldBlock = queue full, frame dropped and counted.
[[nodiscard]] CanStatus send(CanSocket& socket, const CanFrame& frame) noexcept;
/// Sends frames without blocking in one sendmmsg() per kTxBatch frames (a cycle's force frames: one system
/// call). Each frame is tried: one the kernel refuses (queue full, ...) is counted as send() counts it and
/// the rest still go. sent = frames accepted; kOk if all were, else the status of the last refusal.
[[nodiscard]] CanStatus sendBatch(CanSocket& socket, std::span<const CanFrame> frames,
                                  std::size_t& sent) noexcept;
}  // namespace rt

class CanSocket {
 public:
  static constexpr std::size_t kBatch = 32;  ///< frames per recvmmsg() call
  static_assert(kBatch >= 1 && kBatch <= 1024, "recvmmsg batch (UIO_MAXIOV bounds vlen)");
  static constexpr std::size_t kTxBatch = 8;  ///< frames per sendmmsg() call
  static_assert(kTxBatch >= 2 && kTxBatch <= 1024,
                "a cycle's two force frames fit one sendmmsg (UIO_MAXIOV)");

  CanSocket() = default;
  ~CanSocket();
  CanSocket(const CanSocket&) = delete;
  CanSocket& operator=(const CanSocket&) = delete;
  CanSocket(CanSocket&& other) noexcept;
  CanSocket& operator=(CanSocket&& other) noexcept;

  /// Opens, configures and binds the socket. On failure nothing stays open and lastCall()/lastErrno() say
  /// which system call failed.
  [[nodiscard]] CanStatus open(const CanSocketConfig& config);
  /// Convenience for tools and tests: every data frame, error frames decoded, classic only.
  [[nodiscard]] CanStatus open(std::string_view interface);
  /// Closes and opens again with the same configuration (after the interface went down or away). Does not
  /// allocate. Counters and the error tracker's counters are kept; the bus state becomes unknown.
  [[nodiscard]] CanStatus reopen();
  void close();

  /// Brings stats().rx_kernel_drops up to date from the kernel's counter (SO_MEMINFO). SO_RXQ_OVFL only
  /// reports drops with the next frame that is queued, so drops at the end of a burst show up here first.
  /// One getsockopt(), no allocation: call it from the loop at a low rate or from the supervisor's thread
  /// only if it owns the socket. False if the socket is closed or the kernel refused.
  [[nodiscard]] bool syncKernelDrops() noexcept;

  /// Compatibility helpers (one frame); the loop uses rt::receive / rt::send.
  [[nodiscard]] CanStatus read(CanFrame& frame) noexcept;
  [[nodiscard]] CanStatus write(const CanFrame& frame) noexcept { return rt::send(*this, frame); }

  [[nodiscard]] int fd() const { return fd_; }
  [[nodiscard]] bool isOpen() const { return fd_ >= 0; }
  [[nodiscard]] int lastErrno() const { return last_errno_; }
  /// The system call (or check) that last failed, e.g. "setsockopt(CAN_RAW_FILTER)".
  [[nodiscard]] const char* lastCall() const { return last_call_; }
  /// "lastCall(): strerror(lastErrno())" for logs (allocates; not for the loop).
  [[nodiscard]] std::string describeLastError() const;
  [[nodiscard]] const CanSocketConfig& config() const { return config_; }
  [[nodiscard]] const CanSocketStats& stats() const { return stats_; }
  [[nodiscard]] CanErrorTracker& errors() { return errors_; }
  [[nodiscard]] const CanErrorTracker& errors() const { return errors_; }
  /// Interface index the socket is bound to (0 when closed).
  [[nodiscard]] int ifindex() const { return ifindex_; }

 private:
  friend CanStatus rt::receive(CanSocket&, std::span<CanFrame>, std::size_t&) noexcept;
  friend CanStatus rt::sendBatch(CanSocket&, std::span<const CanFrame>, std::size_t&) noexcept;

  CanStatus openConfigured();
  /// The kernel frame for `frame` in buf: its MTU, or 0 if this socket cannot send it (counted tx_invalid).
  std::size_t prepareTx(const CanFrame& frame, canfd_frame& buf) noexcept;
  /// Counts a refused send as its errno says and returns the status.
  CanStatus noteTxError(int err) noexcept;
  void noteSocketDrops(std::uint32_t drops) noexcept;
  CanStatus failOpen(int fd, const char* call, CanStatus status);

  // Control-message room per frame: the timestamp and the drop counter.
  static constexpr std::size_t kControlBytes =
      CMSG_SPACE(sizeof(timespec)) + CMSG_SPACE(sizeof(std::uint32_t));
  struct RxSlot {
    canfd_frame frame;
    alignas(cmsghdr) std::array<unsigned char, kControlBytes> control;
  };

  int fd_ = -1;
  int ifindex_ = 0;
  int last_errno_ = 0;
  const char* last_call_ = "";
  bool configured_ = false;  ///< open() accepted config_ (reopen() may use it)
  CanSocketConfig config_{};
  std::vector<can_filter> filters_{};  ///< built by open(), reused by reopen()
  CanSocketStats stats_{};
  std::uint32_t socket_drops_ = 0;  ///< SO_RXQ_OVFL value of the current socket (cumulative per socket)
  CanErrorTracker errors_{};
  std::array<RxSlot, kBatch> rx_{};
  std::array<iovec, kBatch> iov_{};
  std::array<mmsghdr, kBatch> msgs_{};
  std::array<canfd_frame, kTxBatch> tx_{};
  std::array<iovec, kTxBatch> tx_iov_{};
  std::array<mmsghdr, kTxBatch> tx_msgs_{};
};

/// Builds the exact-match filter for one configured ID (also used by tests): standard IDs match only standard
/// data frames of that ID, extended only extended; remote requests never pass.
[[nodiscard]] can_filter exactIdFilter(canid_t id);
/// True if id is a valid configured ID: <= 0x7FF, or CAN_EFF_FLAG | <= 0x1FFFFFFF, no other flag bits.
[[nodiscard]] bool isValidRxId(canid_t id);

}  // namespace gripforce::drv
