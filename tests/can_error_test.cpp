// SPDX-License-Identifier: MIT
// SocketCAN error-frame decoding (pure) and the tracker's counters, events and bus state.
#include "drivers/can_error.hpp"

#include <gtest/gtest.h>

#include <string>

#include "support/alloc_counter.hpp"

using gripforce::drv::CanBusState;
using gripforce::drv::CanErrorTracker;
using gripforce::drv::CanFrame;
using gripforce::drv::decodeErrorFrame;
using gripforce::drv::describeEvents;
namespace ev = gripforce::drv::can_event;

namespace {
// An error frame as the kernel's can_dev (alloc_can_err_skb) makes it: CAN_ERR_FLAG | classes, DLC 8.
CanFrame errorFrame(canid_t classes, std::array<std::uint8_t, 8> data = {}) {
  CanFrame f;
  f.id = CAN_ERR_FLAG | classes;
  f.len = CAN_ERR_DLC;
  for (std::size_t i = 0; i < 8; ++i) f.data[i] = data[i];
  return f;
}
}  // namespace

TEST(DecodeErrorFrame, busOffFrameAsCansendInjectsIt) {
  // cansend vcan0 20000040#0000000000000000
  const auto info = decodeErrorFrame(errorFrame(CAN_ERR_BUSOFF));
  EXPECT_EQ(info.events, ev::kBusOff);
  EXPECT_FALSE(info.counters_valid);
}

TEST(DecodeErrorFrame, controllerBitsMapToOverflowWarningPassiveActive) {
  EXPECT_EQ(decodeErrorFrame(errorFrame(CAN_ERR_CRTL, {0, CAN_ERR_CRTL_RX_OVERFLOW})).events,
            ev::kRxOverflow);
  EXPECT_EQ(decodeErrorFrame(errorFrame(CAN_ERR_CRTL, {0, CAN_ERR_CRTL_TX_OVERFLOW})).events,
            ev::kTxOverflow);
  EXPECT_EQ(decodeErrorFrame(errorFrame(CAN_ERR_CRTL, {0, CAN_ERR_CRTL_RX_WARNING})).events,
            ev::kErrorWarning);
  EXPECT_EQ(decodeErrorFrame(errorFrame(CAN_ERR_CRTL, {0, CAN_ERR_CRTL_TX_WARNING})).events,
            ev::kErrorWarning);
  EXPECT_EQ(decodeErrorFrame(errorFrame(CAN_ERR_CRTL, {0, CAN_ERR_CRTL_RX_PASSIVE})).events,
            ev::kErrorPassive);
  EXPECT_EQ(decodeErrorFrame(errorFrame(CAN_ERR_CRTL, {0, CAN_ERR_CRTL_TX_PASSIVE})).events,
            ev::kErrorPassive);
  EXPECT_EQ(decodeErrorFrame(errorFrame(CAN_ERR_CRTL, {0, CAN_ERR_CRTL_ACTIVE})).events, ev::kErrorActive);
  EXPECT_EQ(
      decodeErrorFrame(errorFrame(CAN_ERR_CRTL, {0, CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_TX_PASSIVE}))
          .events,
      ev::kRxOverflow | ev::kErrorPassive);
  // data[1] means nothing without the CAN_ERR_CRTL class.
  EXPECT_EQ(decodeErrorFrame(errorFrame(CAN_ERR_ACK, {0, CAN_ERR_CRTL_RX_OVERFLOW})).events, ev::kNoAck);
}

TEST(DecodeErrorFrame, everyClassBitHasItsEvent) {
  EXPECT_EQ(decodeErrorFrame(errorFrame(CAN_ERR_TX_TIMEOUT)).events, ev::kTxTimeout);
  EXPECT_EQ(decodeErrorFrame(errorFrame(CAN_ERR_ACK)).events, ev::kNoAck);
  EXPECT_EQ(decodeErrorFrame(errorFrame(CAN_ERR_BUSERROR)).events, ev::kBusError);
  EXPECT_EQ(decodeErrorFrame(errorFrame(CAN_ERR_RESTARTED)).events, ev::kRestarted);
  const auto arb = decodeErrorFrame(errorFrame(CAN_ERR_LOSTARB, {7}));
  EXPECT_EQ(arb.events, ev::kLostArbitration);
  EXPECT_EQ(arb.lost_arbitration_bit, 7);
  const auto prot =
      decodeErrorFrame(errorFrame(CAN_ERR_PROT, {0, 0, CAN_ERR_PROT_STUFF, CAN_ERR_PROT_LOC_CRC_SEQ}));
  EXPECT_EQ(prot.events, ev::kProtocol);
  EXPECT_EQ(prot.protocol_type, CAN_ERR_PROT_STUFF);
  EXPECT_EQ(prot.protocol_location, CAN_ERR_PROT_LOC_CRC_SEQ);
  const auto trx = decodeErrorFrame(errorFrame(CAN_ERR_TRX, {0, 0, 0, 0, CAN_ERR_TRX_CANH_NO_WIRE}));
  EXPECT_EQ(trx.events, ev::kTransceiver);
  EXPECT_EQ(trx.transceiver, CAN_ERR_TRX_CANH_NO_WIRE);
  const auto all = decodeErrorFrame(errorFrame(CAN_ERR_MASK & 0x1FF, {0, 0xFF}));
  EXPECT_EQ(all.events, (1u << ev::kCount) - 1u) << "every event bit reachable";
}

TEST(DecodeErrorFrame, errorCountersFromDataSixAndSeven) {
  const auto with_flag = decodeErrorFrame(errorFrame(CAN_ERR_CRTL | CAN_ERR_CNT, {0, 0, 0, 0, 0, 0, 0, 0}));
  EXPECT_TRUE(with_flag.counters_valid);
  EXPECT_EQ(with_flag.tx_error_count, 0);
  const auto filled =
      decodeErrorFrame(errorFrame(CAN_ERR_CRTL, {0, CAN_ERR_CRTL_TX_PASSIVE, 0, 0, 0, 0, 130, 5}));
  EXPECT_TRUE(filled.counters_valid);
  EXPECT_EQ(filled.tx_error_count, 130);
  EXPECT_EQ(filled.rx_error_count, 5);
}

TEST(DecodeErrorFrame, dataFrameHasNoEvents) {
  CanFrame f;
  f.id = 0x040;  // same low bits as CAN_ERR_BUSOFF, but a data frame
  f.len = 8;
  f.data[1] = 0xFF;
  const auto info = decodeErrorFrame(f);
  EXPECT_EQ(info.events, 0u);
  CanErrorTracker tracker;
  tracker.record(f);
  EXPECT_EQ(tracker.counters().error_frames, 0u);
  EXPECT_EQ(tracker.state(), CanBusState::kUnknown);
}

TEST(CanErrorTracker, busOffThenRestartFollowsTheStateMachine) {
  CanErrorTracker t;
  EXPECT_EQ(t.state(), CanBusState::kUnknown);
  t.record(errorFrame(CAN_ERR_CRTL, {0, CAN_ERR_CRTL_TX_WARNING}));
  EXPECT_EQ(t.state(), CanBusState::kErrorWarning);
  t.record(errorFrame(CAN_ERR_CRTL, {0, CAN_ERR_CRTL_TX_PASSIVE}));
  EXPECT_EQ(t.state(), CanBusState::kErrorPassive);
  t.record(errorFrame(CAN_ERR_BUSOFF));
  EXPECT_EQ(t.state(), CanBusState::kBusOff);
  t.record(errorFrame(CAN_ERR_ACK));  // other errors do not end bus-off
  EXPECT_EQ(t.state(), CanBusState::kBusOff);
  t.record(errorFrame(CAN_ERR_RESTARTED));
  EXPECT_EQ(t.state(), CanBusState::kErrorActive);
  EXPECT_EQ(t.counters().error_frames, 5u);
  EXPECT_EQ(t.counters().bus_off, 1u);
  EXPECT_EQ(t.counters().restarted, 1u);
  EXPECT_EQ(t.counters().error_passive, 1u);
  EXPECT_EQ(t.counters().error_warning, 1u);
  EXPECT_EQ(t.counters().no_ack, 1u);
  // Bus-off and passive in one frame: the more severe state wins.
  t.record(errorFrame(CAN_ERR_BUSOFF | CAN_ERR_CRTL, {0, CAN_ERR_CRTL_TX_PASSIVE}));
  EXPECT_EQ(t.state(), CanBusState::kBusOff);
  t.resetState();
  EXPECT_EQ(t.state(), CanBusState::kUnknown);
  EXPECT_EQ(t.counters().bus_off, 2u) << "resetState keeps the counters";
}

TEST(CanErrorTracker, takeEventsReturnsEachEventOnce) {
  CanErrorTracker t;
  t.record(errorFrame(CAN_ERR_BUSOFF));
  t.record(errorFrame(CAN_ERR_CRTL, {0, CAN_ERR_CRTL_RX_OVERFLOW}));
  EXPECT_EQ(t.pendingEvents(), ev::kBusOff | ev::kRxOverflow);
  EXPECT_EQ(t.takeEvents(), ev::kBusOff | ev::kRxOverflow);
  EXPECT_EQ(t.takeEvents(), 0u);
  EXPECT_EQ(t.counters().rx_overflow, 1u);
}

TEST(CanErrorTracker, recordNeverAllocates) {
  CanErrorTracker t;
  const CanFrame f = errorFrame(CAN_ERR_BUSOFF | CAN_ERR_CRTL | CAN_ERR_PROT, {0, 0xFF, 0xFF, 0x08});
  gripforce::test::AllocationScope scope;
  for (int i = 0; i < 1000; ++i) t.record(f);
  const std::uint32_t events = t.takeEvents();
  char buf[256];
  const std::size_t n = describeEvents(events, buf, sizeof(buf));
  EXPECT_EQ(scope.count(), 0u);
  EXPECT_GT(n, 0u);
  EXPECT_EQ(t.counters().error_frames, 1000u);
}

TEST(DescribeEvents, namesBitsCommaSeparatedAndTruncatesSafely) {
  char buf[64];
  EXPECT_EQ(describeEvents(0, buf, sizeof(buf)), 4u);
  EXPECT_STREQ(buf, "none");
  describeEvents(ev::kBusOff | ev::kRxOverflow, buf, sizeof(buf));
  EXPECT_STREQ(buf, "bus-off,rx-overflow");
  char small[8];
  EXPECT_EQ(describeEvents(ev::kBusOff | ev::kRxOverflow, small, sizeof(small)), 7u);
  EXPECT_STREQ(small, "bus-off");
  EXPECT_EQ(describeEvents(ev::kBusOff, buf, 0), 0u);
  EXPECT_STREQ(gripforce::drv::can_event::name(1u << 20), "?");
  EXPECT_STREQ(toString(CanBusState::kBusOff), "bus-off");
}
