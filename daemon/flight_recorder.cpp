// SPDX-License-Identifier: MIT
#include "daemon/flight_recorder.hpp"

#include <bit>
#include <cstring>

#include "drivers/candump_log.hpp"

namespace gripforce::daemon {

FlightRecorder::FlightRecorder(std::size_t capacity)
    : capacity_(capacity), slots_(capacity > 0 ? new Slot[capacity] : nullptr) {
  // Touch every slot now so the loop never takes a first-write page fault (mlockall covers what follows).
  for (std::size_t i = 0; i < capacity_; ++i) {
    for (auto& w : slots_[i].words) w.store(0, std::memory_order_relaxed);
  }
}

void FlightRecorder::push(const drv::CanFrame& frame) noexcept {
  if (capacity_ == 0) return;
  const std::uint64_t index = next_.load(std::memory_order_relaxed);
  Slot& slot = slots_[index % capacity_];
  std::array<std::uint64_t, kFrameWords> w;
  std::memcpy(w.data(), &frame, sizeof(frame));
  slot.stamp.store(2 * index + 1, std::memory_order_relaxed);
  // Release stores: a reader that sees any new word also sees the odd stamp on its second load.
  for (std::size_t i = 0; i < kFrameWords; ++i) slot.words[i].store(w[i], std::memory_order_release);
  slot.stamp.store(2 * (index + 1), std::memory_order_release);
  next_.store(index + 1, std::memory_order_release);
}

std::vector<drv::CanFrame> FlightRecorder::snapshot() const {
  std::vector<drv::CanFrame> out;
  if (capacity_ == 0) return out;
  const std::uint64_t end = next_.load(std::memory_order_acquire);
  const std::uint64_t begin = end > capacity_ ? end - capacity_ : 0;
  out.reserve(static_cast<std::size_t>(end - begin));
  for (std::uint64_t i = begin; i < end; ++i) {
    const Slot& slot = slots_[i % capacity_];
    const std::uint64_t before = slot.stamp.load(std::memory_order_acquire);
    if (before != 2 * (i + 1)) continue;  // being written, or already overwritten by a newer frame
    std::array<std::uint64_t, kFrameWords> w;
    // Acquire loads keep the second stamp load after them.
    for (std::size_t k = 0; k < kFrameWords; ++k) w[k] = slot.words[k].load(std::memory_order_acquire);
    if (slot.stamp.load(std::memory_order_relaxed) != before) continue;
    out.push_back(std::bit_cast<drv::CanFrame>(w));
  }
  return out;
}

long long FlightRecorder::dump(const std::string& path, const std::string& iface, std::string& error) const {
  const std::vector<drv::CanFrame> frames = snapshot();
  drv::CandumpWriter writer;
  if (!writer.open(path)) {
    error = writer.error();
    return -1;
  }
  for (const drv::CanFrame& f : frames) {
    if (!writer.write(f, iface)) {
      error = writer.error();
      return -1;
    }
  }
  if (!writer.close()) {
    error = writer.error();
    return -1;
  }
  return static_cast<long long>(frames.size());
}

}  // namespace gripforce::daemon
