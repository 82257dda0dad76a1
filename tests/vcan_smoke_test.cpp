// SPDX-License-Identifier: MIT
// Proves the vcan harness: can-utils and project code exchange frames over a real vcan interface.
#include <gtest/gtest.h>
#include <poll.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>

#include "drivers/can_socket.hpp"

using gripforce::drv::CanFrame;
using gripforce::drv::CanSocket;
using gripforce::drv::CanStatus;

namespace {
// Wait up to timeout_ms for one frame; kernel scheduling in a guest (UML, QEMU) can be slow.
CanStatus readWithin(CanSocket& socket, CanFrame& frame, int timeout_ms) {
  pollfd pfd{socket.fd(), POLLIN, 0};
  if (::poll(&pfd, 1, timeout_ms) <= 0) return CanStatus::kWouldBlock;
  return socket.read(frame);
}
}  // namespace

TEST(VcanSmoke, socketReceivesWhatCansendSends) {
  CanSocket socket;
  ASSERT_EQ(socket.open("vcan0"), CanStatus::kOk) << "cannot open vcan0 (" << toString(socket.open("vcan0"))
                                                  << "): run this test through tools/with-vcan";
  ASSERT_EQ(std::system("cansend vcan0 123#DEADBEEF01020304"), 0);
  CanFrame frame{};
  ASSERT_EQ(readWithin(socket, frame, 5000), CanStatus::kOk);
  EXPECT_EQ(frame.id, 0x123u);
  ASSERT_EQ(frame.len, 8);
  const std::array<std::uint8_t, 8> expected{0xDE, 0xAD, 0xBE, 0xEF, 0x01, 0x02, 0x03, 0x04};
  for (int i = 0; i < 8; ++i) EXPECT_EQ(frame.data[i], expected[i]) << "byte " << i;
}

TEST(VcanSmoke, candumpRecordsWhatSocketSends) {
  // candump logs one frame with ID 0x2A5 and exits; we keep sending until it has bound and seen one.
  FILE* dump = ::popen("timeout 20 candump -L -n 1 vcan1,2A5:7FF", "r");
  ASSERT_NE(dump, nullptr);
  std::atomic<bool> stop{false};
  std::thread sender([&stop] {
    CanSocket tx;
    if (tx.open("vcan1") != CanStatus::kOk) return;
    CanFrame frame{};
    frame.id = 0x2A5;
    frame.len = 3;
    frame.data[0] = 0x11;
    frame.data[1] = 0x22;
    frame.data[2] = 0x33;
    for (int i = 0; i < 200 && !stop.load(); ++i) {
      (void)tx.write(frame);
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });
  std::array<char, 256> line{};
  const bool got = std::fgets(line.data(), line.size(), dump) != nullptr;
  stop = true;
  sender.join();
  const int status = ::pclose(dump);
  ASSERT_TRUE(got) << "candump saw nothing on vcan1 (status " << status << ")";
  const std::string text(line.data());
  // candump -L: "(seconds.micros) vcan1 2A5#112233"
  EXPECT_NE(text.find(" vcan1 2A5#112233"), std::string::npos) << text;
}
