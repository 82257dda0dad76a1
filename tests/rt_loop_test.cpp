// SPDX-License-Identifier: MIT
// The real-time loop itself, in this process, over a real vcan interface (inside tools/with-vcan): after
// start-up it allocates nothing and takes no page fault over 10⁵ cycles, counted with the allocation hook and
// getrusage(RUSAGE_THREAD) minor faults rather than timed.
#include "daemon/rt_loop.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <thread>

#include "daemon/estimator_factory.hpp"
#include "daemon/realtime.hpp"
#include "drivers/candump_log.hpp"
#include "support/alloc_counter.hpp"

using namespace gripforce;

namespace {
const std::string kData = std::string(GRIPFORCE_BINARY_DIR) + "/test-data/daemon";

// 10⁵ cycles. GRIPFORCE_RT_LOOP_CYCLES lowers that for instrumented builds too slow for it in a guest (the
// tsan preset sets it; docs/testing.md); 0 if it is not a number of at least 2000 (warm-up is 1000).
std::uint64_t cyclesToRun() {
  const char* v = std::getenv("GRIPFORCE_RT_LOOP_CYCLES");
  if (v == nullptr || *v == '\0') return 100'000;
  char* end = nullptr;
  const unsigned long long n = std::strtoull(v, &end, 10);
  return *end == '\0' && n >= 2000 ? n : 0;
}
}  // namespace

TEST(Loop, allocatesNothingAndTakesNoPageFaultOver100kCycles) {
  const std::uint64_t kCycles = cyclesToRun();
  ASSERT_GT(kCycles, 0u) << "GRIPFORCE_RT_LOOP_CYCLES must be a whole number >= 2000";
  if (kCycles != 100'000)
    std::printf("GRIPFORCE_RT_LOOP_CYCLES: %llu cycles\n", static_cast<unsigned long long>(kCycles));
  daemon::DaemonConfig config;
  config.can.interface = "vcan0";
  config.realtime.priority = 0;  // no RT kernel here; the counts do not depend on it
  config.loop.resync_s = 10.0;
  std::string error;
  auto estimator = daemon::buildEstimator(config, kData + "/gp2.gpm", error);
  ASSERT_TRUE(estimator) << error;
  daemon::EstimatorExchange exchange;
  exchange.setInitial(estimator.get());

  drv::CanSocketConfig can;
  can.interface = config.can.interface;
  for (std::uint32_t i = 0; i < 4; ++i) can.rx_ids.push_back(config.protocol.motor_base_id + i);
  drv::CanSocket socket;
  ASSERT_EQ(socket.open(can), drv::CanStatus::kOk)
      << socket.describeLastError() << " (run in tools/with-vcan)";

  daemon::FlightRecorder recorder(60'000);
  daemon::LoopStatus status;
  daemon::LatencyHistogram latency(10'000), compute(10'000);
  daemon::Loop loop(config, daemon::Loop::Parts{socket, recorder, status, latency, compute, exchange});
  ASSERT_TRUE(loop.init(error)) << error;

  // Motor frames of a simulated recording, repeated with a running sequence number.
  std::vector<drv::MotorFeedback> motors;
  const drv::Codec codec;
  for (const auto& r : drv::readCandumpLog(kData + "/replay.log")) {
    drv::MotorFeedback m;
    if (codec.decodeMotor(r.frame, m) == drv::DecodeStatus::kOk) motors.push_back(m);
  }
  ASSERT_GE(motors.size(), 400u);

  std::thread sender([&] {
    drv::CanSocket tx;
    if (tx.open("vcan0") != drv::CanStatus::kOk) {
      loop.requestStop();
      return;
    }
    for (std::uint64_t k = 0; k < kCycles; ++k) {
      // At most 16 cycles (64 frames, well inside the socket's receive queue) ahead of the loop: a flood
      // would only measure drops. Sleeping, not spinning: UML has one CPU and every sched_yield is a slow
      // system call.
      while (status.read().cycles + 16 < k) {
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      }
      for (std::size_t i = 0; i < 4; ++i) {
        drv::MotorFeedback m = motors[(k * 4 + i) % (motors.size() / 4 * 4)];
        m.sequence = static_cast<std::uint8_t>(k);
        drv::CanFrame f;
        (void)codec.encodeMotor(m, f);
        while (drv::rt::send(tx, f) == drv::CanStatus::kWouldBlock) std::this_thread::yield();
      }
    }
    for (daemon::LoopSnapshot c = status.read(); c.cycles < kCycles && c.wakeups < 50 * kCycles;
         c = status.read()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    loop.requestStop();
  });

  const daemon::RealtimeReport rt = daemon::applyRealtime(config.realtime);
  EXPECT_TRUE(rt.memory_locked) << (rt.failures.empty() ? "" : rt.failures[0]);
  test::AllocationScope scope;
  const std::uint64_t cycles = loop.run();
  const std::size_t allocations = scope.count();
  sender.join();

  const daemon::LoopSnapshot c = status.read();
  std::printf(
      "cycles %llu (complete %llu, stale %llu), kernel drops %llu, allocations in the loop %zu, "
      "minor faults after warm-up %lld, compute p50 %lld us\n",
      static_cast<unsigned long long>(cycles), static_cast<unsigned long long>(c.complete),
      static_cast<unsigned long long>(c.stale), static_cast<unsigned long long>(c.rx_dropped_kernel),
      allocations, loop.minorFaultsAfterWarmup(), static_cast<long long>(compute.summary().p50_us));
  EXPECT_GE(cycles, kCycles);
  EXPECT_EQ(allocations, 0u) << "the loop allocated";
#if defined(__SANITIZE_THREAD__)
  // ThreadSanitizer's runtime faults on the loop thread for its own bookkeeping of the synchronisation it
  // models on file descriptors (two threads ping-ponging over a socketpair take ~240 minor faults per 19,000
  // messages under -fsanitize=thread, 0 without): the count measures the instrumentation, not the loop. It is
  // asserted in every other build (docs/testing.md).
  std::printf("ThreadSanitizer build: the page-fault count above is not checked\n");
#else
  EXPECT_EQ(loop.minorFaultsAfterWarmup(), 0) << "the loop page-faulted after warm-up";
#endif
  // Stale cycles are allowed (a guest may preempt the sender inside a cycle for longer than the deadline);
  // they are counted, and most cycles must be complete for the counts above to mean anything.
  EXPECT_EQ(c.cycles, cycles) << "the last snapshot is the loop's final count";
  EXPECT_EQ(c.complete + c.stale, cycles);
  EXPECT_GE(c.complete, kCycles * 9 / 10);
}
