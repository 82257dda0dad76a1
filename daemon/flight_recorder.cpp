// SPDX-License-Identifier: MIT
#include "daemon/flight_recorder.hpp"

#include <dirent.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <string_view>
#include <utility>

#include "drivers/candump_log.hpp"
#include "drivers/output_file.hpp"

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

long long FlightRecorder::dump(int fd, const std::string& iface, std::string& error) const {
  const std::vector<drv::CanFrame> frames = snapshot();
  std::string text;
  text.reserve(frames.size() * 64);
  std::array<char, drv::kCandumpLineMax> line{};
  for (const drv::CanFrame& f : frames) {
    const std::size_t n = drv::formatCandumpLine(f, iface, line.data(), line.size());
    if (n == 0) {
      error = "a frame cannot be formatted";
      return -1;
    }
    text.append(line.data(), n);
  }
  if (const int err = drv::writeAll(fd, text.data(), text.size()); err != 0) {
    error = std::string("write: ") + std::strerror(err);
    return -1;
  }
  if (::fsync(fd) != 0) {
    error = std::string("fsync: ") + std::strerror(errno);
    return -1;
  }
  return static_cast<long long>(frames.size());
}

std::string RecorderDumps::fileName(const timespec& real, unsigned counter, const char* reason) {
  std::tm tm{};
  gmtime_r(&real.tv_sec, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof(stamp), "%Y%m%dT%H%M%S", &tm);
  char name[128];
  std::snprintf(name, sizeof(name), "gripforced-%s.%09ldZ-%03u-%s.log", stamp,
                static_cast<long>(real.tv_nsec), counter, reason);
  return name;
}

namespace {

constexpr unsigned kNameAttempts = 1000;  ///< counter values tried for one timestamp (3 digits)

bool isOurDumpName(std::string_view name) {
  return name.starts_with("gripforced-") && name.ends_with(".log");
}

// The directory, opened without following a symlink; created (0700) if it does not exist.
int openDirectory(const std::string& path, std::string& error) {
  constexpr int kFlags = O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC;
  int fd = ::open(path.c_str(), kFlags);
  if (fd < 0 && errno == ENOENT && ::mkdir(path.c_str(), 0700) == 0) fd = ::open(path.c_str(), kFlags);
  if (fd < 0) {
    const int err = errno;
    struct stat st {};
    const bool link = ::lstat(path.c_str(), &st) == 0 && S_ISLNK(st.st_mode);
    error = path + (link ? ": is a symlink, which is not followed" : ": " + std::string(std::strerror(err)));
  }
  return fd;
}

}  // namespace

RecorderDumps::Result RecorderDumps::write(const FlightRecorder& recorder, const std::string& iface,
                                           const char* reason, const timespec& real,
                                           std::int64_t monotonic_ns) {
  Result r;
  const auto interval_ns = static_cast<std::int64_t>(config_.min_interval_s * 1e9);
  if (any_ && monotonic_ns - last_ns_ < interval_ns) {
    ++skipped_;
    r.kind = Result::Kind::kRateLimited;
    r.skipped = skipped_;
    return r;
  }
  // The limit counts attempts, so a directory that keeps failing is not retried (and logged) every second.
  any_ = true;
  last_ns_ = monotonic_ns;
  r.skipped = std::exchange(skipped_, 0);
  const int dir = openDirectory(config_.directory, r.error);
  if (dir < 0) return r;
  int fd = -1;
  std::string name;
  for (unsigned counter = 0; counter < kNameAttempts && fd < 0; ++counter) {
    name = fileName(real, counter, reason);
    fd = ::openat(dir, name.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0600);
    if (fd < 0 && errno != EEXIST) break;
  }
  r.path = config_.directory + "/" + name;
  if (fd < 0) {
    r.error = std::strerror(errno);
    ::close(dir);
    return r;
  }
  r.frames = recorder.dump(fd, iface, r.error);
  const bool closed = ::close(fd) == 0;
  if (r.frames < 0 || !closed) {
    if (r.error.empty()) r.error = std::string("close: ") + std::strerror(errno);
    ::unlinkat(dir, name.c_str(), 0);  // a truncated dump must not look like a whole one
    ::close(dir);
    return r;
  }
  r.kind = Result::Kind::kWritten;
  r.deleted = enforceRetention(dir, name);
  ::close(dir);
  return r;
}

std::uint64_t RecorderDumps::enforceRetention(int dir_fd, const std::string& newest) {
  struct Dump {
    std::string name;
    std::uint64_t bytes;
  };
  std::vector<Dump> dumps;
  const int list_fd = ::dup(dir_fd);
  if (list_fd < 0) return 0;
  DIR* d = ::fdopendir(list_fd);
  if (d == nullptr) {
    ::close(list_fd);
    return 0;
  }
  while (const dirent* e = ::readdir(d)) {
    if (!isOurDumpName(e->d_name)) continue;
    struct stat st {};
    // Only regular files of ours: a symlink or another user's file is never deleted.
    if (::fstatat(dir_fd, e->d_name, &st, AT_SYMLINK_NOFOLLOW) != 0 || !S_ISREG(st.st_mode) ||
        st.st_uid != ::geteuid())
      continue;
    dumps.push_back({e->d_name, static_cast<std::uint64_t>(st.st_size)});
  }
  ::closedir(d);
  std::sort(dumps.begin(), dumps.end(), [](const Dump& a, const Dump& b) { return a.name < b.name; });
  std::uint64_t total = 0;
  for (const Dump& x : dumps) total += x.bytes;
  const auto max_bytes = static_cast<std::uint64_t>(config_.max_total_mib) << 20;
  const auto max_files = static_cast<std::size_t>(config_.max_files);
  std::uint64_t deleted = 0;
  std::size_t count = dumps.size();
  for (const Dump& x : dumps) {
    if (count <= max_files && total <= max_bytes) break;
    if (x.name == newest) continue;  // the dump just written is always kept
    if (::unlinkat(dir_fd, x.name.c_str(), 0) != 0) continue;
    --count;
    total -= x.bytes;
    ++deleted;
  }
  return deleted;
}

}  // namespace gripforce::daemon
