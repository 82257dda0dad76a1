// SPDX-License-Identifier: MIT
// Link monitor parts that need no CAN: interface presence through rtnetlink on the host's loopback, a missing
// interface, the state mapping. Down/up, re-open and bus-off on vcan are in socketcan_vcan_test.cpp.
#include "drivers/link_monitor.hpp"

#include <gtest/gtest.h>
#include <linux/can/netlink.h>

using gripforce::drv::busStateFromSocketcan;
using gripforce::drv::CanBusState;
using gripforce::drv::CanErrorTracker;
using gripforce::drv::CanFrame;
using gripforce::drv::LinkMonitor;
using gripforce::drv::LinkMonitorConfig;
using gripforce::drv::LinkPresence;

TEST(LinkMonitor, loopbackIsUpAndHasNoCanController) {
  LinkMonitor monitor;
  LinkMonitorConfig config;
  config.interface = "lo";
  ASSERT_TRUE(monitor.open(config)) << monitor.error();
  EXPECT_GE(monitor.fd(), 0);
  const auto& s = monitor.poll(0);
  EXPECT_EQ(monitor.error(), "");
  EXPECT_EQ(s.presence, LinkPresence::kUp);
  EXPECT_GT(s.ifindex, 0);
  EXPECT_TRUE(s.came_up) << "the first poll that finds the link up reports it";
  EXPECT_FALSE(s.went_down);
  EXPECT_EQ(s.bus, CanBusState::kUnknown) << "not a CAN controller: unknown, not an error";
  EXPECT_FALSE(s.bus_from_controller);
  EXPECT_FALSE(s.counters_known);
  EXPECT_FALSE(s.restart_ms_known);
  EXPECT_TRUE(monitor.linkUp());
  const std::uint64_t epoch = monitor.epoch();
  const auto& again = monitor.poll(100000);
  EXPECT_FALSE(again.came_up);
  EXPECT_FALSE(again.went_down);
  EXPECT_EQ(monitor.epoch(), epoch);
}

TEST(LinkMonitor, missingInterfaceIsReportedNotFailed) {
  LinkMonitor monitor;
  LinkMonitorConfig config;
  config.interface = "nosuchcan7";
  ASSERT_TRUE(monitor.open(config)) << monitor.error();
  const auto& s = monitor.poll(0);
  EXPECT_EQ(monitor.error(), "");
  EXPECT_EQ(s.presence, LinkPresence::kMissing);
  EXPECT_EQ(s.ifindex, 0);
  EXPECT_FALSE(monitor.linkUp());
  gripforce::drv::CanSocket socket;
  EXPECT_EQ(monitor.service(socket, 1000), gripforce::drv::CanStatus::kNetDown);
}

TEST(LinkMonitor, badInterfaceNameIsRefused) {
  LinkMonitor monitor;
  LinkMonitorConfig config;
  config.interface = "";
  EXPECT_FALSE(monitor.open(config));
  EXPECT_NE(monitor.error(), "");
  config.interface = "abcdefghijklmnop";
  EXPECT_FALSE(monitor.open(config));
}

TEST(LinkMonitor, busStateFallsBackToTheSocketsErrorFrames) {
  LinkMonitor monitor;
  LinkMonitorConfig config;
  config.interface = "lo";
  ASSERT_TRUE(monitor.open(config));
  CanErrorTracker errors;
  CanFrame busoff;
  busoff.id = CAN_ERR_FLAG | CAN_ERR_BUSOFF;
  busoff.len = 8;
  errors.record(busoff);
  const auto& s = monitor.poll(0, &errors);
  EXPECT_EQ(s.bus, CanBusState::kBusOff);
  EXPECT_FALSE(s.bus_from_controller);
  EXPECT_FALSE(s.restart_requested) << "no controller to restart";
  EXPECT_EQ(monitor.restartsRequested(), 0u);
}

TEST(BusStateFromSocketcan, mapsEveryState) {
  EXPECT_EQ(busStateFromSocketcan(CAN_STATE_ERROR_ACTIVE), CanBusState::kErrorActive);
  EXPECT_EQ(busStateFromSocketcan(CAN_STATE_ERROR_WARNING), CanBusState::kErrorWarning);
  EXPECT_EQ(busStateFromSocketcan(CAN_STATE_ERROR_PASSIVE), CanBusState::kErrorPassive);
  EXPECT_EQ(busStateFromSocketcan(CAN_STATE_BUS_OFF), CanBusState::kBusOff);
  EXPECT_EQ(busStateFromSocketcan(CAN_STATE_STOPPED), CanBusState::kUnknown);
  EXPECT_EQ(busStateFromSocketcan(CAN_STATE_SLEEPING), CanBusState::kUnknown);
  EXPECT_EQ(busStateFromSocketcan(99), CanBusState::kUnknown);
}

using gripforce::drv::BusOffRecovery;

TEST(BusOffRecovery, kernelRestartsWhenRestartMsIsSet) {
  BusOffRecovery r(0.1, 5.0);
  for (std::int64_t t = 0; t < 10'000'000; t += 50'000) EXPECT_FALSE(r.due(t, true, true, true, 100)) << t;
  EXPECT_TRUE(r.waitingForKernel());
  EXPECT_FALSE(r.due(10'000'000, false, true, true, 100));
  EXPECT_FALSE(r.waitingForKernel());
}

TEST(BusOffRecovery, manualRestartAfterDelayThenBacksOff) {
  BusOffRecovery r(0.1, 0.5);
  EXPECT_FALSE(r.due(0, true, true, true, 0)) << "bus-off just seen: wait first";
  EXPECT_FALSE(r.due(99'999, true, true, true, 0));
  ASSERT_TRUE(r.due(100'000, true, true, true, 0));
  r.attempted(100'000);
  EXPECT_DOUBLE_EQ(r.currentDelay_s(), 0.2);
  EXPECT_FALSE(r.due(299'999, true, true, true, 0));
  ASSERT_TRUE(r.due(300'000, true, true, true, 0));
  r.attempted(300'000);
  EXPECT_DOUBLE_EQ(r.currentDelay_s(), 0.4);
  r.attempted(700'000);
  EXPECT_DOUBLE_EQ(r.currentDelay_s(), 0.5) << "capped at max_delay_s";
  // Leaving bus-off resets the back-off.
  EXPECT_FALSE(r.due(800'000, false, true, true, 0));
  EXPECT_DOUBLE_EQ(r.currentDelay_s(), 0.1);
  EXPECT_FALSE(r.due(900'000, true, true, true, 0));
  EXPECT_TRUE(r.due(1'000'000, true, true, true, 0));
}

TEST(BusOffRecovery, neverRestartsWhatCannotBeRestarted) {
  BusOffRecovery r(0.1, 5.0);
  // No controller (vcan: state from error frames) or restarts disabled, or restart-ms unknown.
  for (std::int64_t t = 0; t < 2'000'000; t += 100'000) {
    EXPECT_FALSE(r.due(t, true, false, true, 0));
    EXPECT_FALSE(r.due(t, true, true, false, 0));
  }
  EXPECT_FALSE(r.waitingForKernel());
}
