// SPDX-License-Identifier: MIT
#include "daemon/realtime.hpp"

#include <gtest/gtest.h>
#include <pthread.h>

#include <string>

using namespace gripforce::daemon;

namespace {
// Runs fn on a thread with a stack of stack_kib KiB.
template <typename Fn>
void onStack(std::size_t stack_kib, Fn fn) {
  pthread_attr_t attr;
  ASSERT_EQ(::pthread_attr_init(&attr), 0);
  ASSERT_EQ(::pthread_attr_setstacksize(&attr, stack_kib * 1024), 0);
  pthread_t t;
  ASSERT_EQ(::pthread_create(
                &t, &attr,
                [](void* p) -> void* {
                  (*static_cast<Fn*>(p))();
                  return nullptr;
                },
                &fn),
            0);
  ::pthread_join(t, nullptr);
  ::pthread_attr_destroy(&attr);
}
}  // namespace

TEST(Realtime, prefaultLargerThanTheThreadStackIsRefusedWithTheSizes) {
  std::string fits, too_big;
  onStack(1024, [&] {
    fits = stackPrefaultProblem(256);
    too_big = stackPrefaultProblem(1024);
  });
  EXPECT_EQ(fits, "");
  EXPECT_NE(too_big.find("prefault_stack_kib = 1024 does not fit the stack"), std::string::npos) << too_big;
  EXPECT_NE(too_big.find("of 1024 KiB are free"), std::string::npos) << too_big;
  EXPECT_EQ(stackPrefaultProblem(0), "");
}

TEST(Realtime, applyRealtimeReportsATooLargePrefaultInsteadOfCrashing) {
  RealtimeConfig c;
  c.lock_memory = false;
  c.priority = 0;
  c.prefault_stack_kib = 4096;
  RealtimeReport r;
  onStack(1024, [&] { r = applyRealtime(c); });  // touching 4 MiB of a 1 MiB stack would be a SIGSEGV
  EXPECT_FALSE(r.stack_prefaulted);
  ASSERT_EQ(r.failures.size(), 1u);
  EXPECT_NE(r.failures[0].find("does not fit the stack"), std::string::npos) << r.failures[0];
  c.prefault_stack_kib = 256;
  onStack(1024, [&] { r = applyRealtime(c); });
  EXPECT_TRUE(r.stack_prefaulted);
  EXPECT_TRUE(r.failures.empty());
}

TEST(Realtime, unavailableCpuMakesTheReportDegraded) {
  RealtimeConfig c;
  c.lock_memory = false;
  c.priority = 0;
  c.prefault_stack_kib = 0;
  c.cpu = 1023;  // beyond any CPU this machine has online
  RealtimeReport r;
  onStack(1024, [&] { r = applyRealtime(c); });
  EXPECT_TRUE(r.degraded());
  EXPECT_FALSE(r.affinity_set);
}
