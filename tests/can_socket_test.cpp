// SPDX-License-Identifier: MIT
// The parts of the SocketCAN driver that need no kernel CAN: filters, configuration checks, closed-socket
// behaviour. Everything that talks to a real interface is in socketcan_vcan_test.cpp.
#include "drivers/can_socket.hpp"

#include <gtest/gtest.h>

#include <array>

#include "support/alloc_counter.hpp"

using gripforce::drv::CanFrame;
using gripforce::drv::CanSocket;
using gripforce::drv::CanSocketConfig;
using gripforce::drv::CanStatus;
using gripforce::drv::exactIdFilter;
using gripforce::drv::isValidRxId;
namespace rt = gripforce::drv::rt;

namespace {
// What the kernel's raw filter does (net/can/af_can.c): (frame_id & mask) == (filter_id & mask).
bool passes(const can_filter& f, canid_t frame_id) {
  return (frame_id & f.can_mask) == (f.can_id & f.can_mask);
}
}  // namespace

TEST(ExactIdFilter, standardIdPassesOnlyThatStandardDataFrame) {
  const can_filter f = exactIdFilter(0x110);
  EXPECT_TRUE(passes(f, 0x110));
  EXPECT_FALSE(passes(f, 0x111));
  EXPECT_FALSE(passes(f, 0x110 | CAN_RTR_FLAG)) << "remote requests are not data";
  EXPECT_FALSE(passes(f, 0x110 | CAN_EFF_FLAG)) << "extended 0x110 is another ID";
  EXPECT_FALSE(passes(f, 0x510)) << "all 11 bits compared";
}

TEST(ExactIdFilter, extendedIdPassesOnlyThatExtendedDataFrame) {
  const can_filter f = exactIdFilter(CAN_EFF_FLAG | 0x18FF0110);
  EXPECT_TRUE(passes(f, CAN_EFF_FLAG | 0x18FF0110));
  EXPECT_FALSE(passes(f, CAN_EFF_FLAG | 0x08FF0110));
  EXPECT_FALSE(passes(f, 0x110));
  EXPECT_FALSE(passes(f, CAN_EFF_FLAG | CAN_RTR_FLAG | 0x18FF0110));
}

TEST(IsValidRxId, acceptsElevenAndTwentyNineBitIdsOnly) {
  EXPECT_TRUE(isValidRxId(0x0));
  EXPECT_TRUE(isValidRxId(0x7FF));
  EXPECT_FALSE(isValidRxId(0x800));
  EXPECT_TRUE(isValidRxId(CAN_EFF_FLAG | 0x1FFFFFFF));
  EXPECT_FALSE(isValidRxId(CAN_RTR_FLAG | 0x123));
  EXPECT_FALSE(isValidRxId(CAN_ERR_FLAG | 0x40));
}

TEST(CanSocket, badConfigurationIsRefusedBeforeAnySystemCall) {
  CanSocket socket;
  CanSocketConfig config;
  config.interface = "";
  EXPECT_EQ(socket.open(config), CanStatus::kNoSuchDevice);
  config.interface = "abcdefghijklmnop";  // 16 characters: IFNAMSIZ is 16 with the NUL
  EXPECT_EQ(socket.open(config), CanStatus::kNoSuchDevice);
  config.interface = "vcan0";
  config.rx_ids = {0x110, 0x800};
  EXPECT_EQ(socket.open(config), CanStatus::kInvalidArgument);
  EXPECT_NE(std::string(socket.lastCall()).find("rx_ids"), std::string::npos);
  config.rx_ids.assign(gripforce::drv::kMaxRxIds + 1, 0x110);
  EXPECT_EQ(socket.open(config), CanStatus::kInvalidArgument);
  EXPECT_FALSE(socket.isOpen());
  EXPECT_EQ(socket.reopen(), CanStatus::kClosed) << "nothing was ever opened";
}

TEST(CanSocket, closedSocketReportsClosedWithoutAllocating) {
  CanSocket socket;
  std::array<CanFrame, 8> frames{};
  std::size_t count = 99;
  gripforce::test::AllocationScope scope;
  EXPECT_EQ(rt::receive(socket, frames, count), CanStatus::kClosed);
  EXPECT_EQ(rt::send(socket, frames[0]), CanStatus::kClosed);
  EXPECT_EQ(scope.count(), 0u);
  EXPECT_EQ(count, 0u);
}

TEST(CanStatus, everyStatusHasAName) {
  for (int s = 0; s <= static_cast<int>(CanStatus::kIoError); ++s)
    EXPECT_STRNE(toString(static_cast<CanStatus>(s)), "?") << s;
}
