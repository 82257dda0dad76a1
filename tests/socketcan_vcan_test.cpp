// SPDX-License-Identifier: MIT
// The SocketCAN driver, candump log format and link monitor against real vcan interfaces and the real
// can-utils (run inside tools/with-vcan). Guests (UML, QEMU) are slow: traffic is paced (<= 500 frames/s) and
// every test counts the kernel's drops instead of assuming there are none.
#include <dirent.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "drivers/can_socket.hpp"
#include "drivers/candump_log.hpp"
#include "drivers/link_monitor.hpp"
#include "support/alloc_counter.hpp"

using gripforce::drv::CanBusState;
using gripforce::drv::CandumpWriter;
using gripforce::drv::CanFrame;
using gripforce::drv::CanSocket;
using gripforce::drv::CanSocketConfig;
using gripforce::drv::CanStatus;
using gripforce::drv::formatCandumpLine;
using gripforce::drv::kCandumpLineMax;
using gripforce::drv::LinkMonitor;
using gripforce::drv::LinkMonitorConfig;
using gripforce::drv::LinkPresence;
namespace rt = gripforce::drv::rt;
namespace ev = gripforce::drv::can_event;

namespace {

std::int64_t realtimeUs() {
  timespec ts{};
  ::clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000 + ts.tv_nsec / 1000;
}

std::int64_t monotonicUs() {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000 + ts.tv_nsec / 1000;
}

void sleepMs(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }

int sh(const std::string& command) { return std::system(command.c_str()); }

// Receives until `want` frames arrived or nothing came for idle_ms; returns what arrived.
std::vector<CanFrame> receiveFrames(CanSocket& socket, std::size_t want, int idle_ms = 2000) {
  std::vector<CanFrame> got;
  std::array<CanFrame, 64> batch{};
  while (got.size() < want) {
    pollfd p{socket.fd(), POLLIN, 0};
    if (::poll(&p, 1, idle_ms) <= 0) break;
    std::size_t n = 0;
    const CanStatus s = rt::receive(socket, batch, n);
    got.insert(got.end(), batch.begin(), batch.begin() + static_cast<std::ptrdiff_t>(n));
    if (s != CanStatus::kOk && s != CanStatus::kWouldBlock) break;
  }
  return got;
}

CanFrame frame(canid_t id, std::vector<std::uint8_t> bytes, bool fd = false, std::uint8_t fd_flags = 0) {
  CanFrame f;
  f.id = id;
  f.is_fd = fd;
  f.fd_flags = fd_flags;
  f.len = static_cast<std::uint8_t>(bytes.size());
  for (std::size_t i = 0; i < bytes.size(); ++i) f.data[i] = bytes[i];
  return f;
}

void expectSamePayload(const CanFrame& got, const CanFrame& sent, std::size_t k) {
  EXPECT_EQ(got.id, sent.id) << "frame " << k;
  EXPECT_EQ(got.len, sent.len) << "frame " << k;
  EXPECT_EQ(got.is_fd, sent.is_fd) << "frame " << k;
  if (sent.is_fd) {
    // Linux >= 6.1 also sets CANFD_FDF (0x04) on FD frames it delivers: compare the bus flags only.
    EXPECT_EQ(got.fd_flags & (CANFD_BRS | CANFD_ESI), sent.fd_flags & (CANFD_BRS | CANFD_ESI))
        << "frame " << k;
  }
  if (!sent.isRemote()) {
    EXPECT_EQ(got.data, sent.data) << "frame " << k;
  }
}

CanSocketConfig config(const char* iface, std::vector<canid_t> ids) {
  CanSocketConfig c;
  c.interface = iface;
  c.rx_ids = std::move(ids);
  return c;
}

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// The one candump-*.log in dir, or "" if there is none yet.
std::string findCandumpLog(const std::string& dir) {
  std::string found;
  if (DIR* d = ::opendir(dir.c_str())) {
    while (const dirent* e = ::readdir(d)) {
      const std::string name = e->d_name;
      if (name.rfind("candump-", 0) == 0 && name.size() > 4 && name.substr(name.size() - 4) == ".log")
        found = dir + "/" + name;
    }
    ::closedir(d);
  }
  return found;
}

class VcanTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_EQ(sh("ip link show vcan0 >/dev/null 2>&1 && ip link show vcan1 >/dev/null 2>&1"), 0)
        << "vcan0/vcan1 missing: run this test through tools/with-vcan";
  }
};

}  // namespace

TEST_F(VcanTest, driverReceivesWhatCansendSendsWithKernelTimestamps) {
  CanSocket socket;
  ASSERT_EQ(socket.open(config("vcan0", {0x123, CAN_EFF_FLAG | 0x1ABCDEF0})), CanStatus::kOk)
      << socket.describeLastError();
  const std::int64_t before_us = realtimeUs();
  ASSERT_EQ(sh("cansend vcan0 123#DEADBEEF01020304 && cansend vcan0 1ABCDEF0#A5 && cansend vcan0 123#"), 0);
  const auto got = receiveFrames(socket, 3);
  const std::int64_t after_us = realtimeUs();
  ASSERT_EQ(got.size(), 3u);
  expectSamePayload(got[0], frame(0x123, {0xDE, 0xAD, 0xBE, 0xEF, 0x01, 0x02, 0x03, 0x04}), 0);
  expectSamePayload(got[1], frame(CAN_EFF_FLAG | 0x1ABCDEF0, {0xA5}), 1);
  expectSamePayload(got[2], frame(0x123, {}), 2);
  for (const CanFrame& f : got) {
    EXPECT_NE(f.time_us, 0) << "kernel receive timestamp (SO_TIMESTAMPNS)";
    EXPECT_GE(f.time_us, before_us);  // same clock (CLOCK_REALTIME), so it lies between the two readings
    EXPECT_LE(f.time_us, after_us);
  }
  EXPECT_LE(got[0].time_us, got[1].time_us);
  EXPECT_LE(got[1].time_us, got[2].time_us);
  EXPECT_EQ(socket.stats().rx_frames, 3u);
  EXPECT_EQ(socket.stats().rx_no_timestamp, 0u);
  EXPECT_EQ(socket.stats().rx_kernel_drops, 0u);
}

TEST_F(VcanTest, driverReceivesWhatCanplayerReplaysFromOurLog) {
  // 400 motor frames, 2 ms apart (500 frames/s), written by CandumpWriter and replayed by canplayer.
  char dir_template[] = "/tmp/socketcan_vcan_test.XXXXXX";
  ASSERT_NE(::mkdtemp(dir_template), nullptr);
  const std::string dir = dir_template;
  const std::string log = dir + "/motors.log";
  constexpr int kFrames = 400;
  std::vector<CanFrame> sent;
  CandumpWriter writer;
  ASSERT_TRUE(writer.open(log)) << writer.error();
  for (int k = 0; k < kFrames; ++k) {
    CanFrame f = frame(static_cast<canid_t>(0x110 + k % 4),
                       {static_cast<std::uint8_t>(k), static_cast<std::uint8_t>(k >> 8), 0x5A, 0, 0, 0,
                        static_cast<std::uint8_t>(k / 4), 1});
    f.time_us = 1700000000000000 + 2000 * k;
    sent.push_back(f);
    ASSERT_TRUE(writer.write(f, "vcan0"));
  }
  ASSERT_TRUE(writer.close()) << writer.error();

  CanSocket socket;
  ASSERT_EQ(socket.open(config("vcan0", {0x110, 0x111, 0x112, 0x113})), CanStatus::kOk);
  // Read while canplayer plays, as the daemon would; then ask the kernel for drops at the very end.
  int player_status = -1;
  std::thread player([&] { player_status = sh("canplayer -I " + log); });
  const auto got = receiveFrames(socket, kFrames);
  player.join();
  ASSERT_EQ(player_status, 0);
  ASSERT_TRUE(socket.syncKernelDrops());
  const std::uint64_t drops = socket.stats().rx_kernel_drops;
  std::printf("canplayer -> driver: %zu of %d frames received, %llu dropped by the kernel\n", got.size(),
              kFrames, static_cast<unsigned long long>(drops));
  EXPECT_EQ(got.size() + drops, static_cast<std::size_t>(kFrames))
      << "every frame received or counted as dropped";
  // What arrived is the log in order (a subsequence if frames were dropped).
  std::size_t j = 0;
  for (std::size_t i = 0; i < got.size(); ++i) {
    while (j < sent.size() && (sent[j].id != got[i].id || sent[j].data != got[i].data)) ++j;
    ASSERT_LT(j, sent.size()) << "frame " << i << " was not in the log (or out of order)";
    expectSamePayload(got[i], sent[j], i);
    EXPECT_NE(got[i].time_us, 0);
    if (i > 0) {
      EXPECT_GE(got[i].time_us, got[i - 1].time_us);
    }
    ++j;
  }
  std::remove(log.c_str());
  ::rmdir(dir.c_str());
}

TEST_F(VcanTest, candumpLogEqualsFormatCandumpLineByteForByte) {
  char dir_template[] = "/tmp/socketcan_vcan_test.XXXXXX";
  ASSERT_NE(::mkdtemp(dir_template), nullptr);
  const std::string dir = dir_template;

  // candump -l writes candump-<date>.log into its working directory; "0:0" passes every data frame and
  // "#FFFFFFFF" every error frame. It creates the file after binding, so the file's existence means ready.
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    if (::chdir(dir.c_str()) != 0) ::_exit(126);
    ::execlp("candump", "candump", "-l", "vcan1,0:0,#FFFFFFFF", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  std::string path;
  for (int i = 0; i < 200 && path.empty(); ++i) {
    sleepMs(50);
    path = findCandumpLog(dir);
  }
  ASSERT_FALSE(path.empty()) << "candump -l did not create its log in " << dir;

  CanSocketConfig rx_config = config("vcan1", {});
  rx_config.accept_all_ids = true;
  rx_config.fd_frames = true;
  rx_config.deliver_error_frames = true;
  CanSocket rx;
  ASSERT_EQ(rx.open(rx_config), CanStatus::kOk) << rx.describeLastError();
  CanSocketConfig tx_config = config("vcan1", {});
  tx_config.fd_frames = true;
  CanSocket tx;
  ASSERT_EQ(tx.open(tx_config), CanStatus::kOk);

  // Every form the log format has: classic 0..8 bytes, extended, remote requests with and without DLC,
  // FD with flags, error frames.
  std::vector<CanFrame> sent;
  for (std::uint8_t n = 0; n <= 8; ++n) {
    std::vector<std::uint8_t> bytes;
    for (std::uint8_t i = 0; i < n; ++i) bytes.push_back(static_cast<std::uint8_t>(0x10 * n + i));
    sent.push_back(frame(0x100 + n, bytes));
  }
  sent.push_back(frame(CAN_EFF_FLAG | 0x1ABCDEF0, {0xDE, 0xAD, 0xBE, 0xEF, 0, 1, 2, 0xFF}));
  sent.push_back(frame(CAN_EFF_FLAG | 0x5, {0x01}));
  CanFrame rtr = frame(CAN_RTR_FLAG | 0x7FF, {});
  sent.push_back(rtr);
  rtr.id = CAN_RTR_FLAG | 0x123;
  rtr.len = 4;
  sent.push_back(rtr);
  rtr.id = CAN_RTR_FLAG | CAN_EFF_FLAG | 0x12345;
  rtr.len = 8;
  sent.push_back(rtr);
  std::vector<std::uint8_t> fd12(12), fd64(64);
  for (std::size_t i = 0; i < fd64.size(); ++i) fd64[i] = static_cast<std::uint8_t>(i * 7);
  for (std::size_t i = 0; i < fd12.size(); ++i) fd12[i] = static_cast<std::uint8_t>(0xF0 - i);
  sent.push_back(frame(0x321, fd12, true, CANFD_BRS));
  sent.push_back(frame(CAN_EFF_FLAG | 0x18FF0210, fd64, true, 0));
  sent.push_back(frame(0x322, {}, true, CANFD_BRS | CANFD_ESI));
  sent.push_back(frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, {0, 0, 0, 0, 0, 0, 0, 0}));
  sent.push_back(frame(CAN_ERR_FLAG | CAN_ERR_CRTL, {0, CAN_ERR_CRTL_RX_OVERFLOW, 0, 0, 0, 0, 0, 0}));
  for (int repeat = 0; repeat < 5; ++repeat)  // and some ordinary traffic
    for (canid_t i = 0; i < 4; ++i)
      sent.push_back(frame(0x110 + i, {1, 2, 3, 4, 5, 6, static_cast<std::uint8_t>(repeat), 1}));
  for (const CanFrame& f : sent) {
    ASSERT_EQ(rt::send(tx, f), CanStatus::kOk) << tx.describeLastError();
    sleepMs(2);
  }
  const auto got = receiveFrames(rx, sent.size());
  sleepMs(200);  // let candump read the last frames before it is stopped
  ::kill(pid, SIGTERM);
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status)) << "candump did not exit cleanly";

  ASSERT_EQ(got.size(), sent.size()) << "our receiver dropped " << rx.stats().rx_kernel_drops;
  for (std::size_t k = 0; k < sent.size(); ++k) expectSamePayload(got[k], sent[k], k);

  std::string expected;
  for (const CanFrame& f : got) {
    char line[kCandumpLineMax];
    const std::size_t n = formatCandumpLine(f, "vcan1", line, sizeof(line));
    ASSERT_GT(n, 0u);
    expected.append(line, n);
  }
  const std::string log = readFile(path);
  EXPECT_EQ(log.find("DROPCOUNT"), std::string::npos) << "candump dropped frames:\n" << log;
  EXPECT_EQ(log, expected) << "candump -l and formatCandumpLine differ";
  // And our reader reads candump's own file back to the same frames.
  const auto records = gripforce::drv::readCandumpLog(path);
  ASSERT_EQ(records.size(), got.size());
  for (std::size_t k = 0; k < got.size(); ++k) {
    expectSamePayload(records[k].frame, got[k], k);
    EXPECT_EQ(records[k].frame.time_us, got[k].time_us);
    EXPECT_EQ(records[k].ifaceName(), "vcan1");
  }
  std::remove(path.c_str());
  ::rmdir(dir.c_str());
}

TEST_F(VcanTest, overflowedReceiveQueueCountsEveryDroppedFrame) {
  // A tiny receive buffer nobody reads: the kernel drops frames on this socket and counts them.
  CanSocketConfig rx_config = config("vcan1", {0x2A5});
  rx_config.rcvbuf_bytes = 1;  // the kernel raises it to its minimum (a few frames)
  CanSocket rx;
  ASSERT_EQ(rx.open(rx_config), CanStatus::kOk);
  CanSocket tx;
  ASSERT_EQ(tx.open(config("vcan1", {})), CanStatus::kOk);
  constexpr int kFrames = 100;
  for (int k = 0; k < kFrames; ++k) {
    ASSERT_EQ(rt::send(tx, frame(0x2A5, {static_cast<std::uint8_t>(k)})), CanStatus::kOk);
    sleepMs(1);
  }
  const auto first = receiveFrames(rx, kFrames, 300);
  ASSERT_GT(first.size(), 0u);
  ASSERT_LT(first.size(), static_cast<std::size_t>(kFrames)) << "the receive buffer should have overflowed";
  // SO_RXQ_OVFL: the running total arrives with the next frame queued after the drops.
  ASSERT_EQ(rt::send(tx, frame(0x2A5, {0xEE})), CanStatus::kOk);
  const auto marker = receiveFrames(rx, 1);
  ASSERT_EQ(marker.size(), 1u);
  EXPECT_EQ(marker[0].data[0], 0xEE);
  const std::uint64_t from_cmsg = rx.stats().rx_kernel_drops;
  EXPECT_EQ(first.size() + from_cmsg, static_cast<std::size_t>(kFrames));
  ASSERT_TRUE(rx.syncKernelDrops());
  EXPECT_EQ(rx.stats().rx_kernel_drops, from_cmsg) << "SO_MEMINFO agrees with SO_RXQ_OVFL";
  // The frames that did arrive are the first ones, in order.
  for (std::size_t i = 0; i < first.size(); ++i) EXPECT_EQ(first[i].data[0], i);
  std::printf("rcvbuf minimum, %d frames unread: %zu queued, %llu dropped and counted\n", kFrames,
              first.size(), static_cast<unsigned long long>(from_cmsg));
}

TEST_F(VcanTest, filtersPassExactlyTheConfiguredIds) {
  CanSocket socket;
  ASSERT_EQ(socket.open(config("vcan0", {0x110, 0x111, CAN_EFF_FLAG | 0x18FF0110})), CanStatus::kOk);
  CanSocketConfig tx_config = config("vcan0", {});
  CanSocket tx;
  ASSERT_EQ(tx.open(tx_config), CanStatus::kOk);
  const std::vector<CanFrame> traffic = {
      frame(0x110, {1}),                      // pass
      frame(0x112, {2}),                      // foreign
      frame(CAN_EFF_FLAG | 0x110, {3}),       // same number, extended: foreign
      frame(CAN_RTR_FLAG | 0x110, {}),        // remote request of a configured ID: not data
      frame(0x510, {4}),                      // differs above the low bits
      frame(CAN_EFF_FLAG | 0x18FF0110, {5}),  // pass
      frame(CAN_EFF_FLAG | 0x08FF0110, {6}),  // foreign
      frame(0x111, {7}),                      // pass
      frame(0x300, {8}),                      // foreign
      frame(0x110, {9}),                      // pass (the marker)
  };
  for (const CanFrame& f : traffic) {
    ASSERT_EQ(rt::send(tx, f), CanStatus::kOk);
    sleepMs(2);
  }
  const auto got = receiveFrames(socket, 10, 1000);
  ASSERT_EQ(got.size(), 4u);
  EXPECT_EQ(got[0].data[0], 1);
  EXPECT_EQ(got[1].data[0], 5);
  EXPECT_EQ(got[2].data[0], 7);
  EXPECT_EQ(got[3].data[0], 9);
  EXPECT_EQ(socket.stats().rx_kernel_drops, 0u);

  // An empty ID list receives no data frames at all (a send-only socket).
  CanSocket none;
  ASSERT_EQ(none.open(config("vcan0", {})), CanStatus::kOk);
  ASSERT_EQ(rt::send(tx, frame(0x110, {1})), CanStatus::kOk);
  EXPECT_TRUE(receiveFrames(none, 1, 300).empty());
}

TEST_F(VcanTest, injectedErrorFrameIsDecodedAsBusOff) {
  CanSocket socket;  // error frames decoded, not delivered
  ASSERT_EQ(socket.open(config("vcan0", {0x123})), CanStatus::kOk);
  CanSocketConfig deliver_config = config("vcan0", {});
  deliver_config.deliver_error_frames = true;
  CanSocket deliver;
  ASSERT_EQ(deliver.open(deliver_config), CanStatus::kOk);
  CanSocketConfig blind_config = config("vcan0", {0x123});
  blind_config.error_frames = false;
  CanSocket blind;
  ASSERT_EQ(blind.open(blind_config), CanStatus::kOk);

  ASSERT_EQ(sh("cansend vcan0 20000040#0000000000000000 && cansend vcan0 123#01"), 0);
  const auto got = receiveFrames(socket, 1);
  ASSERT_EQ(got.size(), 1u) << "only the data frame is handed over";
  EXPECT_EQ(got[0].id, 0x123u);
  EXPECT_EQ(socket.stats().rx_error_frames, 1u);
  EXPECT_EQ(socket.errors().state(), CanBusState::kBusOff);
  EXPECT_EQ(socket.errors().counters().bus_off, 1u);
  EXPECT_EQ(socket.errors().takeEvents(), ev::kBusOff);

  const auto delivered = receiveFrames(deliver, 1);
  ASSERT_EQ(delivered.size(), 1u);
  EXPECT_EQ(delivered[0].id, CAN_ERR_FLAG | CAN_ERR_BUSOFF);
  EXPECT_EQ(deliver.errors().state(), CanBusState::kBusOff);

  const auto blind_got = receiveFrames(blind, 1);
  ASSERT_EQ(blind_got.size(), 1u);
  EXPECT_EQ(blind.stats().rx_error_frames, 0u) << "CAN_RAW_ERR_FILTER off: no error frames";

  // vcan has no controller: the monitor reports the bus state from the error frames, "unknown" from
  // libsocketcan, and does not try to restart anything.
  LinkMonitor monitor;
  LinkMonitorConfig mc;
  mc.interface = "vcan0";
  ASSERT_TRUE(monitor.open(mc)) << monitor.error();
  const auto& st = monitor.poll(monotonicUs(), &socket.errors());
  EXPECT_EQ(monitor.error(), "");
  EXPECT_EQ(st.presence, LinkPresence::kUp);
  EXPECT_EQ(st.bus, CanBusState::kBusOff);
  EXPECT_FALSE(st.bus_from_controller);
  EXPECT_FALSE(st.restart_ms_known);
  EXPECT_FALSE(st.counters_known);
  sleepMs(300);
  EXPECT_FALSE(monitor.poll(monotonicUs(), &socket.errors()).restart_requested);
  EXPECT_EQ(monitor.restartsRequested(), 0u);

  ASSERT_EQ(sh("cansend vcan0 20000100#0000000000000000"), 0);  // CAN_ERR_RESTARTED
  (void)receiveFrames(socket, 1, 500);
  EXPECT_EQ(socket.errors().state(), CanBusState::kErrorActive);
  EXPECT_EQ(socket.errors().counters().restarted, 1u);
}

TEST_F(VcanTest, fdReceptionIsOptionalAndKeepsClassicWorking) {
  CanSocketConfig fd_config = config("vcan0", {0x123});
  fd_config.fd_frames = true;
  CanSocket fd_socket;
  ASSERT_EQ(fd_socket.open(fd_config), CanStatus::kOk);
  CanSocket classic;
  ASSERT_EQ(classic.open(config("vcan0", {0x123})), CanStatus::kOk);

  ASSERT_EQ(
      sh("cansend vcan0 123#1122 && cansend vcan0 123##1AABBCCDDEEFF001122334455 && cansend vcan0 123#33"),
      0);
  const auto fd_got = receiveFrames(fd_socket, 3);
  ASSERT_EQ(fd_got.size(), 3u);
  EXPECT_FALSE(fd_got[0].is_fd);
  EXPECT_EQ(fd_got[0].len, 2);
  EXPECT_TRUE(fd_got[1].is_fd);
  EXPECT_EQ(fd_got[1].len, 12);
  EXPECT_EQ(fd_got[1].fd_flags & CANFD_BRS, CANFD_BRS);
  EXPECT_EQ(fd_got[1].data[11], 0x55);
  EXPECT_FALSE(fd_got[2].is_fd);
  EXPECT_EQ(fd_socket.stats().rx_fd_frames, 1u);

  const auto classic_got = receiveFrames(classic, 3, 500);
  ASSERT_EQ(classic_got.size(), 2u) << "a classic socket never sees FD frames";
  EXPECT_EQ(classic_got[0].data[0], 0x11);
  EXPECT_EQ(classic_got[1].data[0], 0x33);

  EXPECT_EQ(rt::send(classic, frame(0x123, {1, 2}, true)), CanStatus::kInvalidArgument);
  EXPECT_EQ(classic.stats().tx_invalid, 1u);
  EXPECT_EQ(rt::send(fd_socket, frame(0x123, std::vector<std::uint8_t>(13), true)),
            CanStatus::kInvalidArgument);
  EXPECT_EQ(rt::send(fd_socket, frame(0x123, std::vector<std::uint8_t>(9))), CanStatus::kInvalidArgument);
}

TEST_F(VcanTest, receiveAndSendNeverAllocate) {
  CanSocket rx;
  ASSERT_EQ(rx.open(config("vcan1", {0x110})), CanStatus::kOk);
  CanSocket tx;
  ASSERT_EQ(tx.open(config("vcan1", {})), CanStatus::kOk);
  std::array<CanFrame, 16> batch{};
  const CanFrame f = frame(0x110, {1, 2, 3, 4, 5, 6, 7, 8});
  std::size_t received = 0;
  std::size_t sent = 0;
  gripforce::test::AllocationScope scope;
  for (int k = 0; k < 200; ++k) {
    if (rt::send(tx, f) == CanStatus::kOk) ++sent;
    std::size_t n = 0;
    if (rt::receive(rx, batch, n) == CanStatus::kOk) received += n;
  }
  const std::size_t allocations = scope.count();
  sleepMs(100);
  std::size_t n = 0;
  if (rt::receive(rx, batch, n) == CanStatus::kOk) received += n;
  EXPECT_EQ(allocations, 0u);
  EXPECT_EQ(sent, 200u);
  EXPECT_EQ(received + rx.stats().rx_kernel_drops, sent);
}

TEST_F(VcanTest, fullTransmitQueueDropsAndCountsWithoutBlocking) {
  // sch_plug holds every frame until released: first its byte limit overflows (ENOBUFS), then with a large
  // limit the socket's send buffer fills (EAGAIN). Either way send() returns at once and counts the drop.
  ASSERT_EQ(sh("modprobe sch_plug 2>/dev/null; "
               "tc qdisc add dev vcan1 root plug limit 160"),
            0)
      << "needs sch_plug (tools/with-vcan loads it in its guests) and tc";
  CanSocket tx;
  ASSERT_EQ(tx.open(config("vcan1", {})), CanStatus::kOk);
  const CanFrame f = frame(0x2A5, {1, 2, 3, 4, 5, 6, 7, 8});
  int ok = 0, dropped = 0;
  for (int k = 0; k < 100; ++k) {
    const CanStatus s = rt::send(tx, f);
    if (s == CanStatus::kOk) ++ok;
    if (s == CanStatus::kWouldBlock) ++dropped;
  }
  EXPECT_GT(ok, 0);
  EXPECT_GT(dropped, 0);
  EXPECT_EQ(ok + dropped, 100);
  EXPECT_EQ(tx.stats().tx_dropped_nobufs + tx.stats().tx_dropped_again, static_cast<std::uint64_t>(dropped));
  EXPECT_GT(tx.stats().tx_dropped_nobufs, 0u) << "qdisc limit: ENOBUFS";
  std::printf("plug limit 160 B: %d sent, %d dropped (ENOBUFS %llu, EAGAIN %llu)\n", ok, dropped,
              static_cast<unsigned long long>(tx.stats().tx_dropped_nobufs),
              static_cast<unsigned long long>(tx.stats().tx_dropped_again));

  ASSERT_EQ(sh("tc qdisc replace dev vcan1 root plug limit 100000000"), 0);
  CanSocket small;
  CanSocketConfig small_config = config("vcan1", {});
  ASSERT_EQ(small.open(small_config), CanStatus::kOk);
  const int sndbuf = 1;  // the kernel rounds it up to its minimum
  ASSERT_EQ(::setsockopt(small.fd(), SOL_SOCKET, SO_SNDBUF, &sndbuf, sizeof(sndbuf)), 0);
  int again = 0;
  for (int k = 0; k < 200; ++k)
    if (rt::send(small, f) == CanStatus::kWouldBlock) ++again;
  EXPECT_GT(small.stats().tx_dropped_again, 0u) << "send buffer full: EAGAIN";
  std::printf("SO_SNDBUF minimum: %d of 200 dropped (EAGAIN %llu)\n", again,
              static_cast<unsigned long long>(small.stats().tx_dropped_again));
  EXPECT_EQ(sh("tc qdisc del dev vcan1 root"), 0);
  sleepMs(100);
  EXPECT_EQ(rt::send(small, f), CanStatus::kOk) << "sending works again once the queue drains";
}

TEST_F(VcanTest, linkDownUpAndRecreateAreSurvivedByReopening) {
  CanSocket socket;
  ASSERT_EQ(socket.open(config("vcan0", {0x123})), CanStatus::kOk);
  LinkMonitor monitor;
  LinkMonitorConfig mc;
  mc.interface = "vcan0";
  ASSERT_TRUE(monitor.open(mc)) << monitor.error();
  ASSERT_EQ(monitor.service(socket, monotonicUs()), CanStatus::kOk);
  EXPECT_EQ(monitor.reopens(), 0u);
  ASSERT_EQ(sh("cansend vcan0 123#01"), 0);
  ASSERT_EQ(receiveFrames(socket, 1).size(), 1u);

  // Down: the kernel reports the error first; frames queued before the down stay readable after it (drain
  // them before reopen(), which would discard them). The monitor sees the down; nothing is re-opened while
  // down.
  ASSERT_EQ(sh("cansend vcan0 123#A1 && cansend vcan0 123#A2 && cansend vcan0 123#A3"), 0);
  sleepMs(100);
  ASSERT_EQ(sh("ip link set vcan0 down"), 0);
  std::array<CanFrame, 8> batch{};
  std::size_t n = 0;
  EXPECT_EQ(rt::receive(socket, batch, n), CanStatus::kNetDown);
  EXPECT_EQ(n, 0u);
  EXPECT_EQ(rt::receive(socket, batch, n), CanStatus::kOk);
  ASSERT_EQ(n, 3u) << "no frame queued before the down is lost";
  EXPECT_EQ(batch[0].data[0], 0xA1);
  EXPECT_EQ(batch[2].data[0], 0xA3);
  EXPECT_EQ(rt::receive(socket, batch, n), CanStatus::kWouldBlock);
  EXPECT_EQ(rt::send(socket, frame(0x123, {1})), CanStatus::kNetDown);
  EXPECT_EQ(monitor.service(socket, monotonicUs()), CanStatus::kNetDown);
  EXPECT_TRUE(monitor.status().went_down);
  EXPECT_EQ(monitor.status().presence, LinkPresence::kDown);
  EXPECT_FALSE(monitor.linkUp());
  EXPECT_EQ(monitor.service(socket, monotonicUs()), CanStatus::kNetDown);
  EXPECT_FALSE(monitor.status().went_down) << "one down, reported once";

  // Up: re-opened, traffic flows again.
  ASSERT_EQ(sh("ip link set vcan0 up"), 0);
  EXPECT_EQ(monitor.service(socket, monotonicUs()), CanStatus::kOk);
  EXPECT_TRUE(monitor.status().came_up);
  EXPECT_EQ(monitor.reopens(), 1u);
  EXPECT_EQ(socket.stats().reopens, 1u);
  ASSERT_EQ(sh("cansend vcan0 123#02"), 0);
  auto got = receiveFrames(socket, 1);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].data[0], 2);

  // A down-up blip between two polls is caught by the netlink events.
  ASSERT_EQ(sh("ip link set vcan0 down && ip link set vcan0 up"), 0);
  EXPECT_EQ(monitor.service(socket, monotonicUs()), CanStatus::kOk);
  EXPECT_TRUE(monitor.status().went_down);
  EXPECT_EQ(monitor.reopens(), 2u);
  ASSERT_EQ(sh("cansend vcan0 123#03"), 0);
  got = receiveFrames(socket, 1);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].data[0], 3);

  // Removed and re-created (a new ifindex): the old socket would be unbound for good; it is re-opened.
  const int old_index = socket.ifindex();
  ASSERT_EQ(sh("ip link del vcan0"), 0);
  EXPECT_EQ(monitor.service(socket, monotonicUs()), CanStatus::kNetDown);
  EXPECT_EQ(monitor.status().presence, LinkPresence::kMissing);
  ASSERT_EQ(sh("ip link add dev vcan0 type vcan && ip link set vcan0 up"), 0);
  EXPECT_EQ(monitor.service(socket, monotonicUs()), CanStatus::kOk);
  EXPECT_EQ(monitor.reopens(), 3u);
  EXPECT_NE(socket.ifindex(), old_index);
  ASSERT_EQ(sh("cansend vcan0 123#04"), 0);
  got = receiveFrames(socket, 1);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].data[0], 4);
  EXPECT_EQ(monitor.downEvents(), 3u);
}
