// SPDX-License-Identifier: MIT
#pragma once
// One gripforced per CAN interface: two would both answer every cycle. The lock is an abstract AF_UNIX socket
// named "gripforced-<interface>" (man 7 unix): bound while the process lives, released by the kernel however
// it ends (SIGKILL included), no file to clean up and none an attacker can plant. Abstract names are per
// network namespace, which is where the CAN interface lives too.
#include <string>

namespace gripforce::daemon {

class InstanceLock {
 public:
  InstanceLock() = default;
  ~InstanceLock();
  InstanceLock(const InstanceLock&) = delete;
  InstanceLock& operator=(const InstanceLock&) = delete;

  /// Takes the lock for `interface`. False with `error` set if another process (or object) holds it or the
  /// socket cannot be made.
  [[nodiscard]] bool acquire(const std::string& interface, std::string& error);
  void release();
  [[nodiscard]] bool held() const { return fd_ >= 0; }

 private:
  int fd_ = -1;
};

}  // namespace gripforce::daemon
