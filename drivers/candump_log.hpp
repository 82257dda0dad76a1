// SPDX-License-Identifier: MIT
#pragma once
// candump log files, the project's lingua franca for recordings: one frame per line,
//   (seconds.micros) iface ID#DATA
// exactly as `candump -l` / `candump -L` of can-utils 2020.11 (Debian 12) writes them and `canplayer` replays
// them. Frame forms (lib.c sprint_canframe):
//   123#DEADBEEF        classic, 3 hex digits of 11-bit ID, 0..8 data bytes as upper-case hex pairs
//   1ABCDEF0#11         extended, 8 hex digits of 29-bit ID
//   123#R  123#R4       remote request, optional DLC digit when the DLC is nonzero
//   20000040#0000...    error frame: CAN_ERR_FLAG | class, always 8 hex digits
//   123##1AABB          CAN FD: '##', one hex digit of flags (CANFD_BRS 1, CANFD_ESI 2), 0..64 data bytes
// candump also writes "DROPCOUNT: dropped N CAN frame(s) on 'iface' socket (total drops M)" lines when its
// socket overflowed; the reader skips them but adds N to droppedFrames() so a lossy recording is never
// mistaken for a complete one.
#include <net/if.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "drivers/can_frame.hpp"

namespace gripforce::drv {

/// Longest line formatCandumpLine can produce: "(" 20-digit seconds "." 6 digits ") " 15-char name " "
/// 8-digit ID "##" flag, 64 data bytes, "\n". 160 bytes is enough; kCandumpLineMax leaves room.
inline constexpr std::size_t kCandumpLineMax = 192;
static_assert(kCandumpLineMax >= 1 + 20 + 1 + 6 + 2 + (IFNAMSIZ - 1) + 1 + 8 + 3 + 2 * CANFD_MAX_DLEN + 1,
              "kCandumpLineMax must hold the longest FD line");

/// Formats "(seconds.micros) iface ID#DATA\n" exactly as `candump -l` (can-utils 2020.11) writes it, from
/// frame.time_us. Real-time safe: no allocation. Returns the length written (0 if cap is too small, the
/// interface name is empty / too long / contains a space, or time_us is negative). No terminating NUL is
/// counted; one is written if there is room for it.
std::size_t formatCandumpLine(const CanFrame& frame, std::string_view iface, char* buf, std::size_t cap);

class OutputFile;  // drivers/output_file.hpp

/// Appends one formatted line to an output file (the offline tools' logs). False, with out.error() saying
/// why, if the frame cannot be formatted (see formatCandumpLine) or the write failed.
[[nodiscard]] bool writeCandumpLine(OutputFile& out, const CanFrame& frame, std::string_view iface);

/// One parsed log line.
struct CandumpRecord {
  CanFrame frame;                      ///< the frame; frame.time_us is the log timestamp [µs since epoch]
  std::array<char, IFNAMSIZ> iface{};  ///< interface name, NUL-terminated
  char direction = '\0';               ///< 'R' or 'T' when candump -x marked the line, else '\0'

  [[nodiscard]] std::string_view ifaceName() const { return std::string_view(iface.data()); }
};

/// Parses one line (a trailing "\n" or "\r\n" is allowed, not needed); on failure returns false and sets
/// *error (if error is not null) to a static message. No allocation.
bool parseCandumpLine(std::string_view line, CandumpRecord& out, const char** error);

/// Buffered candump log writer. write() formats into a fixed buffer allocated by open() and only issues a
/// write(2) when it is full, so it never allocates after open() (file I/O may still block: not for the RT
/// thread).
class CandumpWriter {
 public:
  static constexpr std::size_t kBufferBytes = std::size_t{64} * 1024;
  static_assert(kBufferBytes >= kCandumpLineMax, "the buffer must hold at least one line");

  CandumpWriter() = default;
  ~CandumpWriter();
  CandumpWriter(const CandumpWriter&) = delete;
  CandumpWriter& operator=(const CandumpWriter&) = delete;

  /// Creates or truncates `path`. On failure returns false and error() says "path: strerror(errno)".
  [[nodiscard]] bool open(const std::string& path);
  /// Appends one line. False if the writer is closed, the frame cannot be formatted or a write(2) failed.
  [[nodiscard]] bool write(const CanFrame& frame, std::string_view iface);
  /// Writes the buffer to the file.
  [[nodiscard]] bool flush();
  /// Flushes and closes; false if the final flush or close failed. Safe to call twice.
  bool close();

  [[nodiscard]] bool isOpen() const { return fd_ >= 0; }
  [[nodiscard]] std::uint64_t linesWritten() const { return lines_; }
  [[nodiscard]] const std::string& error() const { return error_; }

 private:
  bool fail(const char* what);

  int fd_ = -1;
  std::string path_;
  std::unique_ptr<char[]> buffer_;
  std::size_t used_ = 0;
  std::uint64_t lines_ = 0;
  std::string error_;
};

/// Line-by-line candump log reader (offline tools and tests).
class CandumpReader {
 public:
  CandumpReader() = default;
  ~CandumpReader();
  CandumpReader(const CandumpReader&) = delete;
  CandumpReader& operator=(const CandumpReader&) = delete;

  /// Opens `path`; on failure returns false and error() says "path: strerror(errno)".
  [[nodiscard]] bool open(const std::string& path);
  /// Reads the next frame line. Returns false at the end of the file or on a malformed line; then failed()
  /// tells which, and error() says "path:line: message". Blank lines and lines starting with '#' are
  /// comments.
  [[nodiscard]] bool next(CandumpRecord& out);
  void close();

  [[nodiscard]] bool failed() const { return !error_.empty(); }
  [[nodiscard]] const std::string& error() const { return error_; }
  /// 1-based number of the line last read.
  [[nodiscard]] std::size_t lineNumber() const { return line_number_; }
  /// Sum of the frames candump reported lost in DROPCOUNT lines so far.
  [[nodiscard]] std::uint64_t droppedFrames() const { return dropped_; }

 private:
  void setError(const char* message);

  std::FILE* file_ = nullptr;
  std::string path_;
  std::string line_;
  std::size_t line_number_ = 0;
  std::uint64_t dropped_ = 0;
  std::string error_;
};

/// Read a whole log; throws std::runtime_error("path:line: message") on a malformed line or "path: reason"
/// if the file cannot be opened.
std::vector<CandumpRecord> readCandumpLog(const std::string& path);

}  // namespace gripforce::drv
