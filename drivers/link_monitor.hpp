// SPDX-License-Identifier: MIT
#pragma once
// Link supervision of one CAN interface, outside the real-time path (a supervisor thread or a tool's loop):
//   - interface presence and up/down: rtnetlink RTM_NEWLINK/RTM_DELLINK events (so a down-up blip between two
//     polls is not missed) plus a direct if_nametoindex + SIOCGIFFLAGS query on every poll();
//   - controller state, error counters and restart-ms through libsocketcan (can_get_state,
//     can_get_berr_counter, can_get_restart_ms). vcan has no controller and answers none of them: that is
//     reported as "unknown", never as an error;
//   - bus-off recovery: with restart-ms > 0 the kernel restarts the controller itself and we only wait; with
//     restart-ms = 0 we call can_do_restart after bus_off_restart_delay_s, backing off while it keeps
//     failing;
//   - re-open: every down, removal or index change of the interface starts a new link epoch; a driver socket
//     opened in an older epoch is re-opened once the link is up again (service(), or the epoch counter for a
//     daemon whose socket belongs to another thread).
#include <linux/netlink.h>

#include <array>
#include <atomic>
#include <cstdint>
#include <string>

#include "drivers/can_error.hpp"
#include "drivers/can_socket.hpp"

namespace gripforce::drv {

struct LinkMonitorConfig {
  std::string interface = "can0";  ///< the interface to supervise
  bool restart_bus_off = true;     ///< restart a bus-off controller when the kernel will not (restart-ms 0)
  double bus_off_restart_delay_s = 0.1;      ///< first manual restart this long after bus-off was seen [s]
  double bus_off_restart_max_delay_s = 5.0;  ///< back-off limit while restarts keep failing [s]
};

enum class LinkPresence : std::uint8_t {
  kMissing,  ///< no interface of that name
  kDown,     ///< exists, administratively down (!IFF_UP)
  kUp,       ///< IFF_UP
};
[[nodiscard]] const char* toString(LinkPresence presence);

/// When to call can_do_restart for a bus-off controller. Pure (no I/O) so the policy is unit-tested without a
/// controller. The kernel restarts by itself after restart-ms when that is > 0 (and refuses a manual
/// restart); only with restart-ms = 0 is a restart ours to do: first after first_delay_s in bus-off, then,
/// while the controller stays bus-off, after twice the previous delay, up to max_delay_s.
class BusOffRecovery {
 public:
  BusOffRecovery(double first_delay_s, double max_delay_s)
      : first_delay_s_(first_delay_s), max_delay_s_(max_delay_s), delay_s_(first_delay_s) {}
  /// True when a manual restart is due now. restartable: a real controller whose restart is allowed.
  [[nodiscard]] bool due(std::int64_t now_us, bool bus_off, bool restartable, bool restart_ms_known,
                         std::uint32_t restart_ms);
  /// Records a restart attempt at now_us: the next one waits twice as long (up to the limit).
  void attempted(std::int64_t now_us);
  /// Bus-off seen and the kernel is expected to restart (restart-ms > 0).
  [[nodiscard]] bool waitingForKernel() const { return waiting_for_kernel_; }
  [[nodiscard]] double currentDelay_s() const { return delay_s_; }

 private:
  double first_delay_s_;
  double max_delay_s_;
  double delay_s_;
  std::int64_t next_us_ = -1;  ///< earliest next attempt; -1 while not bus-off
  bool waiting_for_kernel_ = false;
};

/// What the last poll() found, plus what happened since the poll before.
struct LinkStatus {
  LinkPresence presence = LinkPresence::kMissing;
  int ifindex = 0;       ///< kernel interface index (0 when missing)
  bool running = false;  ///< IFF_RUNNING (carrier; a bus-off controller drops it)
  CanBusState bus =
      CanBusState::kUnknown;         ///< controller state (libsocketcan, else the socket's error frames)
  bool bus_from_controller = false;  ///< bus came from can_get_state (false: unknown or from frames)
  bool stopped = false;              ///< can_get_state said CAN_STATE_STOPPED or SLEEPING
  bool counters_known = false;       ///< can_get_berr_counter answered
  std::uint16_t tx_errors = 0;       ///< TX error counter
  std::uint16_t rx_errors = 0;       ///< RX error counter
  bool restart_ms_known = false;     ///< can_get_restart_ms answered
  std::uint32_t restart_ms = 0;      ///< kernel automatic bus-off restart delay [ms]; 0 = manual
  std::uint64_t epoch = 0;           ///< link epoch: +1 on every down, removal or index change
  // Since the previous poll():
  bool went_down = false;                   ///< the link went down or away (netlink or query)
  bool came_up = false;                     ///< the link is up again after being down or missing
  bool waiting_for_kernel_restart = false;  ///< bus-off and restart-ms > 0: the kernel will restart it
  bool restart_requested = false;           ///< we called can_do_restart
};

class LinkMonitor {
 public:
  LinkMonitor() = default;
  ~LinkMonitor();
  LinkMonitor(const LinkMonitor&) = delete;
  LinkMonitor& operator=(const LinkMonitor&) = delete;

  /// Subscribes to rtnetlink link events. False (and error()) if the netlink socket cannot be made; the
  /// interface need not exist yet.
  [[nodiscard]] bool open(const LinkMonitorConfig& config);
  void close();

  /// Netlink socket (readable when some link changed): put it in the supervisor's epoll set. -1 when closed.
  [[nodiscard]] int fd() const { return nl_fd_; }

  /// Drains link events and queries the interface. now_us: a monotonic clock [µs] for the restart timing.
  /// socket_errors: the driver socket's error tracker, if any, for bus-off seen in error frames (vcan).
  const LinkStatus& poll(std::int64_t now_us, const CanErrorTracker* socket_errors = nullptr);

  /// poll() plus re-open: if `socket` is closed or was opened in an older epoch and the link is up, reopen()
  /// it. Returns kOk if the socket is usable afterwards, kNetDown while the link is down or missing, or the
  /// reopen()'s failure. For a socket used by this thread only (tools, tests, a non-RT loop).
  [[nodiscard]] CanStatus service(CanSocket& socket, std::int64_t now_us);

  /// For a socket owned by the real-time thread: the epoch the link is in, readable from any thread. The RT
  /// thread compares it (one relaxed load per cycle) with the epoch it opened in and calls reopen() when they
  /// differ and linkUp() says so; reopen() does not allocate.
  [[nodiscard]] std::uint64_t epoch() const { return epoch_.load(std::memory_order_acquire); }
  [[nodiscard]] bool linkUp() const { return link_up_.load(std::memory_order_acquire); }

  [[nodiscard]] const LinkStatus& status() const { return status_; }
  [[nodiscard]] const std::string& error() const { return error_; }
  [[nodiscard]] std::uint64_t downEvents() const { return down_events_; }
  [[nodiscard]] std::uint64_t reopens() const { return reopens_; }
  [[nodiscard]] std::uint64_t restartsRequested() const { return restarts_requested_; }
  [[nodiscard]] std::uint64_t restartFailures() const { return restart_failures_; }

 private:
  struct QueryAnswer {
    bool done = false;
    int error = 0;  ///< errno from the kernel (ENODEV: no such interface)
    int ifindex = 0;
    unsigned flags = 0;
    bool is_can_controller = false;
  };
  void handleMessage(const nlmsghdr* h, std::uint32_t query_seq, QueryAnswer& answer);
  void drainNetlink(std::uint32_t query_seq, QueryAnswer& answer);
  void queryInterface();
  void queryController(const CanErrorTracker* socket_errors);
  void superviseBusOff(std::int64_t now_us);
  void newEpoch();

  static constexpr std::size_t kNetlinkBuffer = 16384;  ///< several RTM_NEWLINK messages (~1-2 KiB each)

  LinkMonitorConfig config_{};
  int nl_fd_ = -1;
  std::uint32_t seq_ = 0;           ///< netlink request sequence number
  bool is_can_controller_ = false;  ///< link kind "can" (a real controller libsocketcan can ask)
  alignas(nlmsghdr) std::array<char, kNetlinkBuffer> buf_{};
  LinkStatus status_{};
  std::string error_;
  bool saw_down_ = false;  ///< a down/away since the last poll (from netlink or the query)
  bool was_up_ = false;    ///< presence was kUp at the previous poll
  int last_ifindex_ = 0;
  std::uint64_t socket_epoch_ = 0;  ///< epoch the service()d socket was opened in
  bool socket_epoch_valid_ = false;
  std::atomic<std::uint64_t> epoch_{0};
  std::atomic<bool> link_up_{false};
  BusOffRecovery recovery_{0.1, 5.0};
  std::uint64_t down_events_ = 0;
  std::uint64_t reopens_ = 0;
  std::uint64_t restarts_requested_ = 0;
  std::uint64_t restart_failures_ = 0;
};

/// libsocketcan's CAN_STATE_* to ours; stopped/sleeping and unknown values map to kUnknown.
[[nodiscard]] CanBusState busStateFromSocketcan(int state);

}  // namespace gripforce::drv
