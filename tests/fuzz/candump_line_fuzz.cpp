// SPDX-License-Identifier: MIT
// libFuzzer target: one candump log line (drivers/candump_log.hpp parseCandumpLine). A line it accepts must
// format back (formatCandumpLine) and parse to the same frame, so the fuzzer also checks the writer.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string_view>

#include "drivers/candump_log.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace gripforce::drv;
  const std::string_view line(reinterpret_cast<const char*>(data), size);
  CandumpRecord record;
  const char* error = nullptr;
  if (!parseCandumpLine(line, record, &error)) {
    if (error == nullptr) std::abort();  // a refusal always says why
    return 0;
  }
  char buf[kCandumpLineMax];
  const std::size_t n = formatCandumpLine(record.frame, record.ifaceName(), buf, sizeof buf);
  if (n == 0) return 0;  // e.g. a negative time: parseable, not writable
  CandumpRecord again;
  if (!parseCandumpLine(std::string_view(buf, n), again, &error)) std::abort();
  const CanFrame& a = record.frame;
  const CanFrame& b = again.frame;
  if (a.id != b.id || a.len != b.len || a.is_fd != b.is_fd || a.fd_flags != b.fd_flags ||
      a.time_us != b.time_us || std::memcmp(a.data.data(), b.data.data(), a.data.size()) != 0 ||
      record.ifaceName() != again.ifaceName())
    std::abort();
  return 0;
}
