// SPDX-License-Identifier: MIT
#include "daemon/realtime.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/prctl.h>

#include <cerrno>
#include <cstdint>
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

std::string stackPrefaultProblem(std::int64_t prefault_stack_kib) {
  if (prefault_stack_kib <= 0) return {};
  pthread_attr_t attr;
  if (::pthread_getattr_np(::pthread_self(), &attr) != 0) return "cannot read this thread's stack size";
  void* low = nullptr;
  std::size_t size = 0;
  const int err = ::pthread_attr_getstack(&attr, &low, &size);
  ::pthread_attr_destroy(&attr);
  if (err != 0) return "cannot read this thread's stack size";
  // The stack grows down from low + size; what is left lies between `low` and this frame.
  const char here = 0;
  const auto free_kib = static_cast<std::int64_t>(
      (reinterpret_cast<std::uintptr_t>(&here) - reinterpret_cast<std::uintptr_t>(low)) / 1024);
  if (prefault_stack_kib + kStackHeadroomKib <= free_kib) return {};
  return "[realtime] prefault_stack_kib = " + std::to_string(prefault_stack_kib) +
         " does not fit the stack: " + std::to_string(free_kib) + " KiB of " + std::to_string(size / 1024) +
         " KiB are free, " + std::to_string(kStackHeadroomKib) +
         " KiB must stay free for the loop (lower it, or raise the stack limit: ulimit -s, LimitSTACK=)";
}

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
  if (const std::string problem = stackPrefaultProblem(config.prefault_stack_kib); !problem.empty()) {
    r.failures.push_back(problem);
  } else if (config.prefault_stack_kib > 0) {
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
