// SPDX-License-Identifier: MIT
// The I/O floor for the gripforced latency benchmark (tests/bench/latency_bench.sh, docs/performance.md): a
// minimal raw-socket echo on the project's driver. It collects the 4 motor frames of a cycle (0x110..0x113,
// sequence number in byte 6) and, the moment the 4th arrives, writes the two force frames 0x210 and 0x211
// (byte 4 = sequence number, everything else 0). No estimator, no statistics in the loop: what is left is
// the wake-up, the receive and the two sends that gripforced also pays.
//   can_echo [--interface vcan0]      runs until SIGTERM/SIGINT, then prints its counters to stderr
#include <poll.h>
#include <signal.h>

#include <array>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <span>

#include "drivers/can_socket.hpp"

namespace drv = gripforce::drv;

namespace {

constexpr canid_t kMotorBaseId = 0x110;
constexpr unsigned kMotors = 4;
constexpr canid_t kForceLeftId = 0x210;
constexpr canid_t kForceRightId = 0x211;
constexpr std::size_t kSeqByte = 6;       ///< motor frame: cycle sequence number (docs/protocol.md)
constexpr std::size_t kForceSeqByte = 4;  ///< force frame: sequence number of the input cycle
constexpr unsigned kAllMotors = (1u << kMotors) - 1;
static_assert(kMotors <= 8, "the per-cycle mask is one byte wide");

volatile sig_atomic_t g_stop = 0;
void onSignal(int) { g_stop = 1; }

struct Counters {
  std::uint64_t cycles = 0;         ///< cycles answered (two force frames written)
  std::uint64_t abandoned = 0;      ///< cycles left incomplete because a new sequence number started
  std::uint64_t duplicates = 0;     ///< motor frames repeated within a cycle
  std::uint64_t send_failures = 0;  ///< force frames the driver did not accept
};

namespace rt {

/// Cycle assembly: frames of one sequence number fill a mask; a different number starts a new cycle.
struct Assembler {
  int seq = -1;       ///< sequence number of the cycle being collected, -1 = none
  unsigned mask = 0;  ///< bit i = motor i seen
};

void answer(drv::CanSocket& socket, std::uint8_t seq, Counters& c) noexcept {
  drv::CanFrame f{};
  f.len = 8;
  f.data[kForceSeqByte] = seq;
  f.id = kForceLeftId;
  if (drv::rt::send(socket, f) != drv::CanStatus::kOk) ++c.send_failures;
  f.id = kForceRightId;
  if (drv::rt::send(socket, f) != drv::CanStatus::kOk) ++c.send_failures;
  ++c.cycles;
}

void onFrame(drv::CanSocket& socket, const drv::CanFrame& f, Assembler& a, Counters& c) noexcept {
  const canid_t id = f.rawId();
  if (f.isError() || f.isRemote() || f.len != 8 || id < kMotorBaseId || id >= kMotorBaseId + kMotors) return;
  const int seq = f.data[kSeqByte];
  const unsigned bit = 1u << (id - kMotorBaseId);
  if (seq != a.seq) {
    if (a.seq >= 0 && a.mask != kAllMotors && a.mask != 0) ++c.abandoned;
    a.seq = seq;
    a.mask = 0;
  }
  if ((a.mask & bit) != 0) {
    ++c.duplicates;
    return;
  }
  a.mask |= bit;
  if (a.mask == kAllMotors) answer(socket, static_cast<std::uint8_t>(seq), c);  // later repeats: duplicates
}

}  // namespace rt

}  // namespace

int main(int argc, char** argv) {
  drv::CanSocketConfig config;
  config.interface = "vcan0";
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--interface") == 0 && i + 1 < argc) {
      config.interface = argv[++i];
    } else if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-h") == 0) {
      std::printf(
          "can_echo [--interface IF]: answer every complete motor cycle (0x110..0x113) with force frames\n"
          "0x210/0x211 at once; the I/O floor of tests/bench/latency_bench.sh. Stops on SIGTERM/SIGINT.\n");
      return 0;
    } else {
      std::fprintf(stderr, "can_echo: unknown argument '%s' (see --help)\n", argv[i]);
      return 2;
    }
  }
  for (canid_t i = 0; i < kMotors; ++i) config.rx_ids.push_back(kMotorBaseId + i);
  config.error_frames = false;

  drv::CanSocket socket;
  if (const auto st = socket.open(config); st != drv::CanStatus::kOk) {
    std::fprintf(stderr, "can_echo: cannot open %s: %s (%s)\n", config.interface.c_str(), drv::toString(st),
                 socket.describeLastError().c_str());
    return 1;
  }
  struct sigaction sa {};
  sa.sa_handler = onSignal;  // no SA_RESTART: poll() returns EINTR and the loop sees g_stop
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);
  std::fprintf(stderr, "can_echo: answering on %s\n", config.interface.c_str());

  Counters c;
  rt::Assembler a;
  std::array<drv::CanFrame, drv::CanSocket::kBatch> frames{};
  pollfd pfd{socket.fd(), POLLIN, 0};
  while (g_stop == 0) {
    if (::poll(&pfd, 1, -1) < 0) {
      if (errno == EINTR) continue;
      std::perror("can_echo: poll");
      return 1;
    }
    for (;;) {
      std::size_t n = 0;
      const auto st = drv::rt::receive(socket, std::span<drv::CanFrame>(frames), n);
      for (std::size_t i = 0; i < n; ++i) rt::onFrame(socket, frames[i], a, c);
      if (st != drv::CanStatus::kOk && st != drv::CanStatus::kWouldBlock) {
        std::fprintf(stderr, "can_echo: receive: %s\n", drv::toString(st));
        return 1;
      }
      if (n < frames.size()) break;  // queue drained
    }
  }
  (void)socket.syncKernelDrops();
  const auto& s = socket.stats();
  std::fprintf(stderr,
               "can_echo: cycles=%llu abandoned=%llu duplicates=%llu rx=%llu kernel_drops=%llu tx=%llu "
               "send_failures=%llu\n",
               static_cast<unsigned long long>(c.cycles), static_cast<unsigned long long>(c.abandoned),
               static_cast<unsigned long long>(c.duplicates), static_cast<unsigned long long>(s.rx_frames),
               static_cast<unsigned long long>(s.rx_kernel_drops),
               static_cast<unsigned long long>(s.tx_frames),
               static_cast<unsigned long long>(c.send_failures));
  return 0;
}
