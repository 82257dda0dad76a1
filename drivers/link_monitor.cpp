// SPDX-License-Identifier: MIT
#include "drivers/link_monitor.hpp"

#include <libsocketcan.h>
#include <linux/can/netlink.h>
#include <linux/if_link.h>
#include <linux/netlink.h>
#include <linux/rtnetlink.h>
#include <net/if.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <string_view>

namespace gripforce::drv {
namespace {

// The string value of a netlink attribute (NUL-terminated by the kernel, but never trust that).
std::string_view attrString(const rtattr* a) {
  const auto* p = static_cast<const char*>(RTA_DATA(a));
  const std::size_t n = RTA_PAYLOAD(a);
  return std::string_view(p, strnlen(p, n));
}

struct LinkInfo {
  int ifindex = 0;
  unsigned flags = 0;
  std::string_view name;
  std::string_view kind;  ///< IFLA_INFO_KIND: "can" for a real controller, "vcan", "vxcan", …
};

LinkInfo parseLink(const nlmsghdr* h) {
  LinkInfo info;
  const auto* ifi = static_cast<const ifinfomsg*>(NLMSG_DATA(h));
  info.ifindex = ifi->ifi_index;
  info.flags = ifi->ifi_flags;
  int len = static_cast<int>(IFLA_PAYLOAD(h));
  for (const rtattr* a = IFLA_RTA(ifi); RTA_OK(a, len); a = RTA_NEXT(a, len)) {
    if (a->rta_type == IFLA_IFNAME) {
      info.name = attrString(a);
    } else if (a->rta_type == IFLA_LINKINFO) {
      int nlen = static_cast<int>(RTA_PAYLOAD(a));
      for (const rtattr* n = static_cast<const rtattr*>(RTA_DATA(a)); RTA_OK(n, nlen); n = RTA_NEXT(n, nlen))
        if (n->rta_type == IFLA_INFO_KIND) info.kind = attrString(n);
    }
  }
  return info;
}

}  // namespace

const char* toString(LinkPresence presence) {
  switch (presence) {
    case LinkPresence::kMissing:
      return "missing";
    case LinkPresence::kDown:
      return "down";
    case LinkPresence::kUp:
      return "up";
  }
  return "?";
}

CanBusState busStateFromSocketcan(int state) {
  switch (state) {
    case CAN_STATE_ERROR_ACTIVE:
      return CanBusState::kErrorActive;
    case CAN_STATE_ERROR_WARNING:
      return CanBusState::kErrorWarning;
    case CAN_STATE_ERROR_PASSIVE:
      return CanBusState::kErrorPassive;
    case CAN_STATE_BUS_OFF:
      return CanBusState::kBusOff;
    default:
      return CanBusState::kUnknown;
  }
}

LinkMonitor::~LinkMonitor() { close(); }

void LinkMonitor::close() {
  if (nl_fd_ >= 0) ::close(nl_fd_);
  nl_fd_ = -1;
}

bool LinkMonitor::open(const LinkMonitorConfig& config) {
  close();
  config_ = config;
  error_.clear();
  if (config_.interface.empty() || config_.interface.size() >= IFNAMSIZ) {
    error_ = "link monitor: interface name must have 1..15 characters";
    return false;
  }
  nl_fd_ = ::socket(AF_NETLINK, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, NETLINK_ROUTE);
  if (nl_fd_ < 0) {
    error_ = std::string("link monitor: socket(AF_NETLINK): ") + std::strerror(errno);
    return false;
  }
  sockaddr_nl addr{};
  addr.nl_family = AF_NETLINK;
  addr.nl_groups = RTMGRP_LINK;
  if (::bind(nl_fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr)) != 0) {
    error_ = std::string("link monitor: bind(RTMGRP_LINK): ") + std::strerror(errno);
    close();
    return false;
  }
  status_ = {};
  saw_down_ = false;
  was_up_ = false;
  last_ifindex_ = 0;
  socket_epoch_valid_ = false;
  recovery_ = BusOffRecovery(config_.bus_off_restart_delay_s, config_.bus_off_restart_max_delay_s);
  return true;
}

void LinkMonitor::newEpoch() {
  status_.epoch = epoch_.load(std::memory_order_relaxed) + 1;
  epoch_.store(status_.epoch, std::memory_order_release);
}

// Handles one message: link events for our interface mark a down; the answer to our query fills `query`.
void LinkMonitor::handleMessage(const nlmsghdr* h, std::uint32_t query_seq, QueryAnswer& answer) {
  const bool ours_answer = query_seq != 0 && h->nlmsg_seq == query_seq;
  if (h->nlmsg_type == NLMSG_ERROR) {
    if (ours_answer) {
      const auto* e = static_cast<const nlmsgerr*>(NLMSG_DATA(h));
      answer.done = true;
      answer.error = -e->error;
    }
    return;
  }
  if (h->nlmsg_type != RTM_NEWLINK && h->nlmsg_type != RTM_DELLINK) return;
  const LinkInfo info = parseLink(h);
  const bool ours = info.name == config_.interface || (last_ifindex_ != 0 && info.ifindex == last_ifindex_);
  if (!ours) return;
  if (ours_answer) {
    answer.done = true;
    answer.error = 0;
    answer.ifindex = info.ifindex;
    answer.flags = info.flags;
    answer.is_can_controller = info.kind == "can";
    return;
  }
  if (h->nlmsg_type == RTM_DELLINK || (info.flags & IFF_UP) == 0) saw_down_ = true;
}

// Reads what is queued; with query_seq != 0 keeps reading (briefly waiting) until its answer arrived.
void LinkMonitor::drainNetlink(std::uint32_t query_seq, QueryAnswer& answer) {
  for (int waits = 0;;) {
    const ssize_t n = ::recv(nl_fd_, buf_.data(), buf_.size(), MSG_DONTWAIT);
    if (n < 0) {
      if (errno == EINTR) continue;
      if (errno == ENOBUFS) {  // events were lost: something changed we did not see, assume the worst
        saw_down_ = true;
        continue;
      }
      if ((errno == EAGAIN || errno == EWOULDBLOCK) && query_seq != 0 && !answer.done && waits < 10) {
        pollfd p{nl_fd_, POLLIN, 0};
        (void)::poll(&p, 1, 20);
        ++waits;
        continue;
      }
      return;
    }
    int len = static_cast<int>(n);
    // NLMSG_OK compares the header's unsigned length with the int the netlink API prescribes for `len`.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wsign-compare"
    for (auto* h = reinterpret_cast<const nlmsghdr*>(buf_.data()); NLMSG_OK(h, len); h = NLMSG_NEXT(h, len))
      handleMessage(h, query_seq, answer);
#pragma GCC diagnostic pop
  }
}

void LinkMonitor::queryInterface() {
  // RTM_GETLINK by name: the answer carries flags, index and the link kind (no ioctl, no if_nametoindex
  // race).
  struct {
    nlmsghdr h;
    ifinfomsg ifi;
    alignas(NLMSG_ALIGNTO) char attrs[RTA_SPACE(IFNAMSIZ)];
  } req{};
  req.h.nlmsg_type = RTM_GETLINK;
  req.h.nlmsg_flags = NLM_F_REQUEST;
  req.h.nlmsg_seq = ++seq_;
  if (req.h.nlmsg_seq == 0) req.h.nlmsg_seq = ++seq_;
  req.ifi.ifi_family = AF_UNSPEC;
  auto* a = reinterpret_cast<rtattr*>(req.attrs);
  a->rta_type = IFLA_IFNAME;
  a->rta_len = static_cast<unsigned short>(RTA_LENGTH(config_.interface.size() + 1));
  std::memcpy(RTA_DATA(a), config_.interface.c_str(), config_.interface.size() + 1);
  req.h.nlmsg_len = static_cast<std::uint32_t>(NLMSG_LENGTH(sizeof(ifinfomsg)) + RTA_ALIGN(a->rta_len));

  QueryAnswer answer;
  sockaddr_nl kernel{};
  kernel.nl_family = AF_NETLINK;
  if (::sendto(nl_fd_, &req, req.h.nlmsg_len, 0, reinterpret_cast<const sockaddr*>(&kernel), sizeof(kernel)) <
      0) {
    error_ = std::string("link monitor: RTM_GETLINK: ") + std::strerror(errno);
    drainNetlink(0, answer);
    return;  // keep the previous view; the next poll asks again
  }
  drainNetlink(req.h.nlmsg_seq, answer);
  if (!answer.done) {
    error_ = "link monitor: no answer to RTM_GETLINK";
    return;
  }
  error_.clear();
  if (answer.error != 0) {  // ENODEV: no such interface
    status_.presence = LinkPresence::kMissing;
    status_.ifindex = 0;
    status_.running = false;
    is_can_controller_ = false;
    return;
  }
  status_.ifindex = answer.ifindex;
  status_.presence = (answer.flags & IFF_UP) != 0 ? LinkPresence::kUp : LinkPresence::kDown;
  status_.running = (answer.flags & IFF_RUNNING) != 0;
  is_can_controller_ = answer.is_can_controller;
}

void LinkMonitor::queryController(const CanErrorTracker* socket_errors) {
  status_.bus_from_controller = false;
  status_.stopped = false;
  status_.counters_known = false;
  status_.restart_ms_known = false;
  status_.bus = CanBusState::kUnknown;
  // Only a real controller (link kind "can") has state, counters and restart-ms. vcan/vxcan have none, and
  // libsocketcan would print "no link data found" to stderr on every query, so they are not asked.
  if (status_.presence != LinkPresence::kMissing && is_can_controller_) {
    const char* name = config_.interface.c_str();
    int state = 0;
    if (can_get_state(name, &state) == 0) {
      status_.bus = busStateFromSocketcan(state);
      status_.bus_from_controller = true;
      status_.stopped = state == CAN_STATE_STOPPED || state == CAN_STATE_SLEEPING;
    }
    can_berr_counter bc{};
    if (can_get_berr_counter(name, &bc) == 0) {
      status_.counters_known = true;
      status_.tx_errors = bc.txerr;
      status_.rx_errors = bc.rxerr;
    }
    std::uint32_t restart_ms = 0;
    if (can_get_restart_ms(name, &restart_ms) == 0) {
      status_.restart_ms_known = true;
      status_.restart_ms = restart_ms;
    }
  }
  if (!status_.bus_from_controller && socket_errors != nullptr) status_.bus = socket_errors->state();
}

bool BusOffRecovery::due(std::int64_t now_us, bool bus_off, bool restartable, bool restart_ms_known,
                         std::uint32_t restart_ms) {
  if (!bus_off) {
    next_us_ = -1;
    delay_s_ = first_delay_s_;
    waiting_for_kernel_ = false;
    return false;
  }
  if (next_us_ < 0) next_us_ = now_us + static_cast<std::int64_t>(delay_s_ * 1e6);
  waiting_for_kernel_ = restart_ms_known && restart_ms > 0;
  if (!restartable || !restart_ms_known || restart_ms != 0) return false;
  return now_us >= next_us_;
}

void BusOffRecovery::attempted(std::int64_t now_us) {
  delay_s_ = std::min(2.0 * delay_s_, max_delay_s_);
  next_us_ = now_us + static_cast<std::int64_t>(delay_s_ * 1e6);
}

void LinkMonitor::superviseBusOff(std::int64_t now_us) {
  const bool bus_off = status_.bus == CanBusState::kBusOff && status_.presence == LinkPresence::kUp;
  const bool restartable = config_.restart_bus_off && status_.bus_from_controller;
  const bool due = recovery_.due(now_us, bus_off, restartable, status_.restart_ms_known, status_.restart_ms);
  status_.waiting_for_kernel_restart = recovery_.waitingForKernel();
  if (!due) return;
  ++restarts_requested_;
  status_.restart_requested = true;
  if (can_do_restart(config_.interface.c_str()) != 0) ++restart_failures_;
  recovery_.attempted(now_us);
}

const LinkStatus& LinkMonitor::poll(std::int64_t now_us, const CanErrorTracker* socket_errors) {
  status_.went_down = false;
  status_.came_up = false;
  status_.restart_requested = false;
  status_.waiting_for_kernel_restart = false;
  if (nl_fd_ < 0) return status_;
  QueryAnswer none;
  drainNetlink(0, none);
  queryInterface();
  const bool up = status_.presence == LinkPresence::kUp;
  const bool index_changed = status_.ifindex != 0 && last_ifindex_ != 0 && status_.ifindex != last_ifindex_;
  if (saw_down_ || index_changed || (was_up_ && !up)) {
    newEpoch();
    // A link that stays down (or comes back under a new index) is one down, reported on its first poll.
    if (was_up_) {
      ++down_events_;
      status_.went_down = true;
    }
  }
  status_.came_up = up && (!was_up_ || status_.went_down);
  saw_down_ = false;
  was_up_ = up;
  if (status_.ifindex != 0) last_ifindex_ = status_.ifindex;
  link_up_.store(up, std::memory_order_release);
  queryController(socket_errors);
  superviseBusOff(now_us);
  return status_;
}

CanStatus LinkMonitor::service(CanSocket& socket, std::int64_t now_us) {
  poll(now_us, &socket.errors());
  if (status_.presence != LinkPresence::kUp) return CanStatus::kNetDown;
  const std::uint64_t epoch = epoch_.load(std::memory_order_relaxed);
  if (socket.isOpen() && socket_epoch_valid_ && socket_epoch_ == epoch) return CanStatus::kOk;
  if (socket.isOpen() && !socket_epoch_valid_) {  // first service(): adopt the socket as opened in this epoch
    socket_epoch_ = epoch;
    socket_epoch_valid_ = true;
    return CanStatus::kOk;
  }
  const CanStatus s = socket.reopen();
  if (s == CanStatus::kOk) {
    ++reopens_;
    socket_epoch_ = epoch;
    socket_epoch_valid_ = true;
  }
  return s;
}

}  // namespace gripforce::drv
