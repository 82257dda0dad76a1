// SPDX-License-Identifier: MIT
#pragma once
// Start-up of the real-time thread: memory locking, a pre-faulted stack, SCHED_FIFO and CPU affinity.
// Each step that fails (usually for lack of privilege) is reported once; the daemon runs on, marked degraded,
// unless the configuration says the real-time settings are required.
#include <string>
#include <vector>

#include "daemon/daemon_config.hpp"

namespace gripforce::daemon {

struct RealtimeReport {
  bool memory_locked = false;
  bool stack_prefaulted = false;
  bool fifo_scheduling = false;
  bool affinity_set = false;
  std::vector<std::string> failures;  ///< one line per failed step, with the reason and the fix

  [[nodiscard]] bool degraded() const { return !failures.empty(); }
};

/// Applies config to the calling thread (call it from the thread that will run the loop, before the loop).
[[nodiscard]] RealtimeReport applyRealtime(const RealtimeConfig& config);

}  // namespace gripforce::daemon
