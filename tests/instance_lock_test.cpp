// SPDX-License-Identifier: MIT
#include "daemon/instance_lock.hpp"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <string>

using gripforce::daemon::InstanceLock;

namespace {
// Abstract names are shared by every process in the network namespace: one per test run.
std::string iface(const char* tag) { return std::string(tag) + std::to_string(::getpid()); }
}  // namespace

TEST(InstanceLock, secondHolderOfOneInterfaceIsRefusedWithTheReason) {
  InstanceLock first, second;
  std::string error;
  ASSERT_TRUE(first.acquire(iface("a"), error)) << error;
  EXPECT_FALSE(second.acquire(iface("a"), error));
  EXPECT_NE(error.find("another gripforced already serves " + iface("a")), std::string::npos) << error;
  EXPECT_FALSE(second.held());
}

TEST(InstanceLock, otherInterfacesAreIndependent) {
  InstanceLock a, b;
  std::string error;
  ASSERT_TRUE(a.acquire(iface("b"), error)) << error;
  EXPECT_TRUE(b.acquire(iface("c"), error)) << error;
}

TEST(InstanceLock, releasedWhenTheHolderEndsEvenByKill) {
  const std::string name = iface("d");  // before fork(): the child's pid differs
  std::string error;
  {
    InstanceLock a;
    ASSERT_TRUE(a.acquire(name, error)) << error;
  }
  InstanceLock again;
  EXPECT_TRUE(again.acquire(name, error)) << error;
  again.release();
  // A child takes the lock and is SIGKILLed: the kernel releases it.
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t child = ::fork();
  if (child == 0) {
    InstanceLock held;
    std::string e;
    const char ok = held.acquire(name, e) ? 1 : 0;
    (void)!::write(ready[1], &ok, 1);
    ::pause();
    std::_Exit(0);
  }
  char ok = 0;
  ASSERT_EQ(::read(ready[0], &ok, 1), 1);
  ASSERT_EQ(ok, 1);
  InstanceLock while_child;
  EXPECT_FALSE(while_child.acquire(name, error));
  ::kill(child, SIGKILL);
  ::waitpid(child, nullptr, 0);
  EXPECT_TRUE(while_child.acquire(name, error)) << error;
  ::close(ready[0]);
  ::close(ready[1]);
}
