// SPDX-License-Identifier: MIT
#pragma once
// Start-up of the real-time thread: memory locking, a pre-faulted stack, SCHED_FIFO and CPU affinity.
// Each step that fails (usually for lack of privilege) is reported once; the daemon runs on, marked degraded,
// unless the configuration says the real-time settings are required.
#include <cstdint>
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

/// Stack the calling thread keeps free beyond the prefaulted part, for the loop's own calls [KiB].
inline constexpr std::int64_t kStackHeadroomKib = 64;

/// Empty if `prefault_stack_kib` KiB (plus kStackHeadroomKib) fit in what is left of the calling thread's
/// stack (its size: RLIMIT_STACK for the main thread, the attribute for others); else why not, with the fix.
/// Touching more than that is a SIGSEGV, so start-up and --check-config refuse it.
[[nodiscard]] std::string stackPrefaultProblem(std::int64_t prefault_stack_kib);

/// Applies config to the calling thread (call it from the thread that will run the loop, before the loop).
[[nodiscard]] RealtimeReport applyRealtime(const RealtimeConfig& config);

}  // namespace gripforce::daemon
