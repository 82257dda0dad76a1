// SPDX-License-Identifier: MIT
#include "daemon/realtime.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/prctl.h>

#include <cerrno>
#include <cstring>

namespace gripforce::daemon {
namespace {

// Touch `bytes` of stack below the current frame so later calls never page-fault on it. noinline keeps the
// array on this frame; the volatile writes keep the compiler from removing it.
[[gnu::noinline]] void prefaultStack(std::size_t bytes) {
  constexpr std::size_t kChunk = 4096;
  volatile unsigned char* touched = static_cast<volatile unsigned char*>(__builtin_alloca(bytes));
  for (std::size_t i = 0; i < bytes; i += kChunk) touched[i] = 0;
}

std::string why(const char* what, int err, const char* fix) {
  return std::string(what) + " failed: " + std::strerror(err) + " (" + fix + ")";
}

}  // namespace

RealtimeReport applyRealtime(const RealtimeConfig& config) {
  RealtimeReport r;
  if (config.lock_memory) {
    // Locked pages can still be moved: khugepaged collapses small pages into transparent huge pages, and the
    // loop then takes a minor fault on the new mapping. Opting this process out of THP removes that source;
    // compaction of locked pages is the host's vm.compact_unevictable_allowed (0 on PREEMPT_RT;
    // docs/daemon.md).
    if (::prctl(PR_SET_THP_DISABLE, 1, 0, 0, 0) != 0) {
      r.failures.push_back(
          why("prctl(PR_SET_THP_DISABLE)", errno, "transparent huge pages may fault the loop"));
    }
    if (::mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
      r.memory_locked = true;
    } else {
      r.failures.push_back(
          why("mlockall(MCL_CURRENT|MCL_FUTURE)", errno,
              "needs CAP_IPC_LOCK or LimitMEMLOCK=infinity; page faults may stall the loop"));
    }
  }
  if (config.prefault_stack_kib > 0) {
    prefaultStack(static_cast<std::size_t>(config.prefault_stack_kib) * 1024);
    r.stack_prefaulted = true;
  }
  if (config.priority > 0) {
    sched_param param{};
    param.sched_priority = static_cast<int>(config.priority);
    const int err = ::pthread_setschedparam(::pthread_self(), SCHED_FIFO, &param);
    if (err == 0) {
      r.fifo_scheduling = true;
    } else {
      r.failures.push_back(
          why("SCHED_FIFO priority", err, "needs CAP_SYS_NICE or LimitRTPRIO; runs SCHED_OTHER"));
    }
  }
  if (config.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(static_cast<int>(config.cpu), &set);
    const int err = ::pthread_setaffinity_np(::pthread_self(), sizeof(set), &set);
    if (err == 0) {
      r.affinity_set = true;
    } else {
      r.failures.push_back(why("CPU affinity", err, "is the CPU online and allowed by CPUAffinity=?"));
    }
  }
  return r;
}

}  // namespace gripforce::daemon
