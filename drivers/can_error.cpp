// SPDX-License-Identifier: MIT
#include "drivers/can_error.hpp"

#include <cstring>

namespace gripforce::drv {

const char* can_event::name(std::uint32_t event) {
  switch (event) {
    case kBusOff:
      return "bus-off";
    case kRestarted:
      return "restarted";
    case kErrorPassive:
      return "error-passive";
    case kErrorWarning:
      return "error-warning";
    case kErrorActive:
      return "error-active";
    case kRxOverflow:
      return "rx-overflow";
    case kTxOverflow:
      return "tx-overflow";
    case kTxTimeout:
      return "tx-timeout";
    case kLostArbitration:
      return "lost-arbitration";
    case kProtocol:
      return "protocol-violation";
    case kTransceiver:
      return "transceiver";
    case kNoAck:
      return "no-ack";
    case kBusError:
      return "bus-error";
    default:
      return "?";
  }
}

const char* toString(CanBusState state) {
  switch (state) {
    case CanBusState::kUnknown:
      return "unknown";
    case CanBusState::kErrorActive:
      return "error-active";
    case CanBusState::kErrorWarning:
      return "error-warning";
    case CanBusState::kErrorPassive:
      return "error-passive";
    case CanBusState::kBusOff:
      return "bus-off";
  }
  return "?";
}

CanErrorFrameInfo decodeErrorFrame(const CanFrame& frame) noexcept {
  CanErrorFrameInfo info;
  if (!frame.isError()) return info;
  const canid_t cls = frame.id & CAN_ERR_MASK;
  const auto& d = frame.data;
  std::uint32_t ev = 0;
  if ((cls & CAN_ERR_TX_TIMEOUT) != 0) ev |= can_event::kTxTimeout;
  if ((cls & CAN_ERR_LOSTARB) != 0) {
    ev |= can_event::kLostArbitration;
    info.lost_arbitration_bit = d[0];
  }
  if ((cls & CAN_ERR_CRTL) != 0) {
    info.controller = d[1];
    if ((d[1] & CAN_ERR_CRTL_RX_OVERFLOW) != 0) ev |= can_event::kRxOverflow;
    if ((d[1] & CAN_ERR_CRTL_TX_OVERFLOW) != 0) ev |= can_event::kTxOverflow;
    if ((d[1] & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING)) != 0) ev |= can_event::kErrorWarning;
    if ((d[1] & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) != 0) ev |= can_event::kErrorPassive;
    if ((d[1] & CAN_ERR_CRTL_ACTIVE) != 0) ev |= can_event::kErrorActive;
  }
  if ((cls & CAN_ERR_PROT) != 0) {
    ev |= can_event::kProtocol;
    info.protocol_type = d[2];
    info.protocol_location = d[3];
  }
  if ((cls & CAN_ERR_TRX) != 0) {
    ev |= can_event::kTransceiver;
    info.transceiver = d[4];
  }
  if ((cls & CAN_ERR_ACK) != 0) ev |= can_event::kNoAck;
  if ((cls & CAN_ERR_BUSOFF) != 0) ev |= can_event::kBusOff;
  if ((cls & CAN_ERR_BUSERROR) != 0) ev |= can_event::kBusError;
  if ((cls & CAN_ERR_RESTARTED) != 0) ev |= can_event::kRestarted;
  info.events = ev;
  // Drivers have filled data[6..7] with the counters for years; Linux 6.2 added CAN_ERR_CNT to say so.
  info.counters_valid = (cls & CAN_ERR_CNT) != 0 || d[6] != 0 || d[7] != 0;
  if (info.counters_valid) {
    info.tx_error_count = d[6];
    info.rx_error_count = d[7];
  }
  return info;
}

void CanErrorTracker::record(const CanErrorFrameInfo& info) noexcept {
  const std::uint32_t ev = info.events;
  ++counters_.error_frames;
  const auto count = [ev](std::uint32_t bit, std::uint64_t& counter) {
    if ((ev & bit) != 0) ++counter;
  };
  count(can_event::kBusOff, counters_.bus_off);
  count(can_event::kRestarted, counters_.restarted);
  count(can_event::kErrorPassive, counters_.error_passive);
  count(can_event::kErrorWarning, counters_.error_warning);
  count(can_event::kErrorActive, counters_.error_active);
  count(can_event::kRxOverflow, counters_.rx_overflow);
  count(can_event::kTxOverflow, counters_.tx_overflow);
  count(can_event::kTxTimeout, counters_.tx_timeout);
  count(can_event::kLostArbitration, counters_.lost_arbitration);
  count(can_event::kProtocol, counters_.protocol);
  count(can_event::kTransceiver, counters_.transceiver);
  count(can_event::kNoAck, counters_.no_ack);
  count(can_event::kBusError, counters_.bus_error);
  pending_.fetch_or(ev, std::memory_order_acq_rel);
  last_ = info;
  // Most severe report in the frame wins: bus-off > passive > warning > active; a restart ends bus-off.
  CanBusState next = state_.load(std::memory_order_relaxed);
  if ((ev & can_event::kBusOff) != 0) {
    next = CanBusState::kBusOff;
  } else if ((ev & can_event::kErrorPassive) != 0) {
    next = CanBusState::kErrorPassive;
  } else if ((ev & can_event::kErrorWarning) != 0) {
    next = CanBusState::kErrorWarning;
  } else if ((ev & (can_event::kErrorActive | can_event::kRestarted)) != 0) {
    next = CanBusState::kErrorActive;
  }
  state_.store(next, std::memory_order_release);
}

std::size_t describeEvents(std::uint32_t events, char* buf, std::size_t cap) {
  if (cap == 0) return 0;
  std::size_t n = 0;
  const auto append = [&](const char* text) {
    const std::size_t len = std::strlen(text);
    const std::size_t room = cap - 1 - n;
    const std::size_t k = len < room ? len : room;
    std::memcpy(buf + n, text, k);
    n += k;
  };
  if (events == 0) append("none");
  bool first = true;
  for (std::size_t bit = 0; bit < 32; ++bit) {
    const std::uint32_t mask = 1u << bit;
    if ((events & mask) == 0) continue;
    if (!first) append(",");
    append(can_event::name(mask));
    first = false;
  }
  buf[n] = '\0';
  return n;
}

}  // namespace gripforce::drv
