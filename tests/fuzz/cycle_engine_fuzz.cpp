// SPDX-License-Identifier: MIT
// libFuzzer target: bytes -> a sequence of CAN frames and clock ticks -> the daemon's cycle engine
// (daemon/cycle_engine.hpp: codec decode, cycle assembler, processor), driven as offline replay drives it.
// No estimator, so every emitted force must be sent invalid; the counters must add up.
//
// Input: records of kRecordBytes, a shorter tail is ignored (tests/fuzz/make_corpus writes them from a log):
//   byte 0      clock advance before the record [50 µs]
//   byte 1      bit 7: a tick (no frame); bit 6: extended ID; bit 5: remote; bit 4: FD; bits 0..3: DLC
//   bytes 2..3  ID, little-endian (the codec's IDs are 11-bit; extended IDs take these 16 bits)
//   bytes 4..11 the first 8 data bytes (an FD frame's further bytes repeat them)
#include <linux/can.h>

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "daemon/cycle_engine.hpp"
#include "daemon/daemon_config.hpp"
#include "drivers/can_frame.hpp"
#include "drivers/protocol.hpp"

namespace {

using namespace gripforce;

constexpr std::size_t kRecordBytes = 12;
constexpr std::int64_t kClockStepUs = 50;                 ///< byte 0's unit [µs]
constexpr std::int64_t kStartUs = 1'700'000'000'000'000;  ///< the simulator's default first timestamp [µs]
constexpr std::uint8_t kTick = 0x80;
constexpr std::uint8_t kExtended = 0x40;
constexpr std::uint8_t kRemote = 0x20;
constexpr std::uint8_t kFd = 0x10;
constexpr std::array<std::uint8_t, 16> kFdLength = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64};

const daemon::DaemonConfig& config() {
  static const daemon::DaemonConfig c{};
  return c;
}

/// The emitted cycle: no estimator, so neither jaw may be valid.
void checkOutbox(daemon::rt::CycleEngine& engine) {
  for (std::size_t j = 0; j < drv::kJawCount; ++j) {
    drv::Jaw jaw{};
    drv::ForceEstimate force;
    if (engine.codec().decodeForce(engine.outbox().frames[j], jaw, force) != drv::DecodeStatus::kOk)
      std::abort();
    if ((force.flags & drv::force_flags::kValid) != 0) std::abort();
  }
}

void drain(daemon::rt::CycleEngine& engine, std::int64_t now_ns) {
  while (engine.nextDeadlineNs() <= now_ns && engine.onTick(now_ns) != daemon::rt::CycleEvent::kNone)
    checkOutbox(engine);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  daemon::rt::CycleEngine engine(config());
  engine.setEstimator(nullptr);
  std::int64_t now_us = kStartUs;
  for (std::size_t at = 0; at + kRecordBytes <= size; at += kRecordBytes) {
    const std::uint8_t* r = data + at;
    now_us += r[0] * kClockStepUs;
    const std::int64_t now_ns = now_us * 1000;
    if ((r[1] & kTick) != 0) {
      if (engine.onTick(now_ns) != daemon::rt::CycleEvent::kNone) checkOutbox(engine);
      drain(engine, now_ns);
      continue;
    }
    drv::CanFrame frame;
    frame.id = static_cast<canid_t>(r[2] | (r[3] << 8));
    frame.id = (r[1] & kExtended) != 0 ? (frame.id | CAN_EFF_FLAG) : (frame.id & CAN_SFF_MASK);
    if ((r[1] & kRemote) != 0) frame.id |= CAN_RTR_FLAG;
    frame.is_fd = (r[1] & kFd) != 0;
    const std::uint8_t dlc = r[1] & 0x0F;
    frame.len = frame.is_fd ? kFdLength[dlc] : std::min<std::uint8_t>(dlc, CAN_MAX_DLEN);
    for (std::size_t i = 0; i < frame.len; ++i) frame.data[i] = r[4 + i % 8];
    frame.time_us = now_us;
    if (engine.onFrame(frame, now_ns) != daemon::rt::CycleEvent::kNone) checkOutbox(engine);
    drain(engine, now_ns);
  }
  // The input ends: what is pending goes stale at its deadline.
  std::int64_t now_ns = now_us * 1000;
  for (std::int64_t t = engine.nextDeadlineNs(); t != daemon::rt::kNoDeadline; t = engine.nextDeadlineNs()) {
    now_ns = std::max(now_ns, t);
    if (engine.onTick(now_ns) != daemon::rt::CycleEvent::kNone) checkOutbox(engine);
  }
  const daemon::rt::EngineCounters& c = engine.counters();
  if (c.cycles != c.complete + c.stale + c.inconsistent) std::abort();
  return 0;
}
