// SPDX-License-Identifier: MIT
#include "daemon/loop_stats.hpp"

#include <algorithm>

namespace gripforce::daemon {

LatencyHistogram::LatencyHistogram(std::size_t max_us)
    : size_(max_us + 1), counts_(new std::atomic<std::uint64_t>[max_us + 1]) {
  for (std::size_t i = 0; i < size_; ++i) counts_[i].store(0, std::memory_order_relaxed);
}

void LatencyHistogram::record(std::int64_t latency_us) noexcept {
  const std::int64_t v = std::max<std::int64_t>(latency_us, 0);
  const std::uint64_t n = count_.load(std::memory_order_relaxed);
  if (n == 0 || v < min_us_.load(std::memory_order_relaxed)) min_us_.store(v, std::memory_order_relaxed);
  if (n == 0 || v > max_us_.load(std::memory_order_relaxed)) max_us_.store(v, std::memory_order_relaxed);
  sum_us_.store(sum_us_.load(std::memory_order_relaxed) + v, std::memory_order_relaxed);
  if (static_cast<std::size_t>(v) < size_) {
    bump(counts_[static_cast<std::size_t>(v)]);
  } else {
    bump(overflow_);
  }
  count_.store(n + 1, std::memory_order_relaxed);
}

LatencyHistogram::Summary LatencyHistogram::summary() const {
  Summary s;
  s.count = count_.load(std::memory_order_relaxed);
  if (s.count == 0) return s;
  s.min_us = min_us_.load(std::memory_order_relaxed);
  s.max_us = max_us_.load(std::memory_order_relaxed);
  s.avg_us = static_cast<double>(sum_us_.load(std::memory_order_relaxed)) / static_cast<double>(s.count);
  s.overflows = overflow_.load(std::memory_order_relaxed);
  // Percentiles from the buckets (cyclictest style): the smallest bucket whose cumulative count reaches p·n.
  std::uint64_t total = s.overflows;
  for (std::size_t i = 0; i < size_; ++i) total += bucket(i);
  auto percentile = [&](double p) {
    const auto target = static_cast<std::uint64_t>(p * static_cast<double>(total) + 0.999999);
    std::uint64_t cum = 0;
    for (std::size_t i = 0; i < size_; ++i) {
      cum += bucket(i);
      if (cum >= target && cum > 0) return static_cast<std::int64_t>(i);
    }
    return s.max_us;
  };
  s.p50_us = percentile(0.50);
  s.p99_us = percentile(0.99);
  s.p999_us = percentile(0.999);
  return s;
}

}  // namespace gripforce::daemon
