// SPDX-License-Identifier: MIT
#pragma once
// Counts heap allocations made by the calling thread. Linking tests/support/alloc_counter.cpp replaces the
// global operator new/delete; a test wraps a real-time call in AllocationScope and asserts the count is zero.
#include <cstddef>

namespace gripforce::test {

/// Allocations (operator new / new[] of any form) made by this thread since it started.
[[nodiscard]] std::size_t allocationCount();

/// Counts allocations made by this thread between construction and count().
class AllocationScope {
 public:
  AllocationScope() : start_(allocationCount()) {}
  [[nodiscard]] std::size_t count() const { return allocationCount() - start_; }

 private:
  std::size_t start_;
};

}  // namespace gripforce::test
