// SPDX-License-Identifier: MIT
#include "drivers/candump_log.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <stdexcept>

#include "drivers/output_file.hpp"

namespace gripforce::drv {
namespace {

constexpr char kHexUpper[] = "0123456789ABCDEF";
// The largest whole second whose microseconds still fit CanFrame::time_us (int64).
constexpr std::uint64_t kMaxSeconds = (static_cast<std::uint64_t>(INT64_MAX) - 999999u) / 1000000u;

// Valid CAN FD payload lengths (DLC 0..15 mapped to bytes); any other count cannot be on a bus.
constexpr bool isFdLength(std::size_t n) {
  return n <= 8 || n == 12 || n == 16 || n == 20 || n == 24 || n == 32 || n == 48 || n == 64;
}

int hexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

bool isDigit(char c) { return c >= '0' && c <= '9'; }

// A bounded writer into the caller's buffer; `ok` goes false once anything did not fit.
struct Out {
  char* buf;
  std::size_t cap;
  std::size_t n = 0;
  bool ok = true;

  void put(char c) {
    if (n < cap) {
      buf[n++] = c;
    } else {
      ok = false;
    }
  }
  void hex(std::uint32_t value, int digits) {
    for (int shift = 4 * (digits - 1); shift >= 0; shift -= 4) put(kHexUpper[(value >> shift) & 0xFu]);
  }
  // Decimal, zero-padded to at least min_digits, like printf("%0*lu").
  void dec(std::uint64_t value, int min_digits) {
    char tmp[20];
    int len = 0;
    do {
      tmp[len++] = static_cast<char>('0' + value % 10);
      value /= 10;
    } while (value != 0);
    for (int i = len; i < min_digits; ++i) put('0');
    while (len > 0) put(tmp[--len]);
  }
};

// Parses hex digits into a value; false on a non-hex digit.
bool parseHex(std::string_view text, std::uint32_t& value) {
  value = 0;
  for (char c : text) {
    const int v = hexValue(c);
    if (v < 0) return false;
    value = (value << 4) | static_cast<std::uint32_t>(v);
  }
  return true;
}

bool fail(const char** error, const char* message) {
  if (error != nullptr) *error = message;
  return false;
}

// The frame part "ID#DATA" of a line, as lib.c parse_canframe reads it but strict: anything it would silently
// ignore or truncate is an error here.
bool parseFrame(std::string_view s, CanFrame& f, const char** error) {
  std::size_t idx = 0;
  std::uint32_t id = 0;
  if (s.size() >= 4 && s[3] == '#') {
    if (!parseHex(s.substr(0, 3), id)) return fail(error, "CAN ID: non-hex digit");
    if (id > CAN_SFF_MASK) return fail(error, "CAN ID: standard (3-digit) ID above 0x7FF");
    idx = 4;
  } else if (s.size() >= 9 && s[8] == '#') {
    if (!parseHex(s.substr(0, 8), id)) return fail(error, "CAN ID: non-hex digit");
    if ((id & CAN_ERR_FLAG) != 0) {
      if ((id & ~(CAN_ERR_FLAG | CAN_ERR_MASK)) != 0)
        return fail(error, "CAN ID: error frame ID with RTR/EFF bits");
    } else {
      if (id > CAN_EFF_MASK) return fail(error, "CAN ID: extended (8-digit) ID above 0x1FFFFFFF");
      id |= CAN_EFF_FLAG;
    }
    idx = 9;
  } else {
    return fail(error, "CAN ID: expected 3 or 8 hex digits followed by '#'");
  }
  f.id = id;

  if (idx < s.size() && (s[idx] == 'R' || s[idx] == 'r')) {
    if ((id & CAN_ERR_FLAG) != 0) return fail(error, "error frame cannot be a remote request");
    f.id |= CAN_RTR_FLAG;
    ++idx;
    if (idx < s.size()) {
      const int dlc = hexValue(s[idx]);
      if (dlc < 0 || dlc > CAN_MAX_DLEN || idx + 1 != s.size())
        return fail(error, "remote request: expected at most one DLC digit 0..8 after 'R'");
      f.len = static_cast<std::uint8_t>(dlc);
    }
    return true;
  }

  std::size_t max_len = CAN_MAX_DLEN;
  if (idx < s.size() && s[idx] == '#') {
    if ((id & CAN_ERR_FLAG) != 0) return fail(error, "error frame cannot be a CAN FD frame");
    if (idx + 1 >= s.size()) return fail(error, "CAN FD frame: missing flags digit after '##'");
    const int flags = hexValue(s[idx + 1]);
    if (flags < 0) return fail(error, "CAN FD frame: flags must be one hex digit");
    f.is_fd = true;
    f.fd_flags = static_cast<std::uint8_t>(flags);
    max_len = CANFD_MAX_DLEN;
    idx += 2;
  }

  std::size_t len = 0;
  while (idx < s.size()) {
    if (s[idx] == '.') {  // optional byte separator (cansend syntax; candump -l never writes it)
      ++idx;
      continue;
    }
    if (idx + 1 >= s.size()) return fail(error, "data: odd number of hex digits");
    const int hi = hexValue(s[idx]);
    const int lo = hexValue(s[idx + 1]);
    if (hi < 0 || lo < 0) return fail(error, "data: non-hex digit");
    if (len >= max_len) {
      return fail(error, f.is_fd ? "data: more than 64 bytes in a CAN FD frame"
                                 : "data: more than 8 bytes in a classic frame");
    }
    f.data[len++] = static_cast<std::uint8_t>((hi << 4) | lo);
    idx += 2;
  }
  if (f.is_fd && !isFdLength(len))
    return fail(error, "CAN FD frame: byte count is not a valid CAN FD length");
  f.len = static_cast<std::uint8_t>(len);
  return true;
}

}  // namespace

std::size_t formatCandumpLine(const CanFrame& frame, std::string_view iface, char* buf, std::size_t cap) {
  if (frame.time_us < 0 || iface.empty() || iface.size() >= IFNAMSIZ ||
      iface.find_first_of(" \t\n") != std::string_view::npos)
    return 0;
  Out out{buf, cap};
  const auto time_us = static_cast<std::uint64_t>(frame.time_us);
  // candump: fprintf("(%010lu.%06lu) %*s %s\n", tv_sec, tv_usec, max_devname_len, devname, buf)
  out.put('(');
  out.dec(time_us / 1000000u, 10);
  out.put('.');
  out.dec(time_us % 1000000u, 6);
  out.put(')');
  out.put(' ');
  for (char c : iface) out.put(c);
  out.put(' ');

  // lib.c sprint_canframe(buf, frame, sep = 0, maxdlen = CAN_MAX_DLEN or CANFD_MAX_DLEN)
  const std::size_t max_len = frame.is_fd ? CANFD_MAX_DLEN : CAN_MAX_DLEN;
  const std::size_t len = frame.len > max_len ? max_len : frame.len;
  if ((frame.id & CAN_ERR_FLAG) != 0) {
    out.hex(frame.id & (CAN_ERR_MASK | CAN_ERR_FLAG), 8);
  } else if ((frame.id & CAN_EFF_FLAG) != 0) {
    out.hex(frame.id & CAN_EFF_MASK, 8);
  } else {
    out.hex(frame.id & CAN_SFF_MASK, 3);
  }
  out.put('#');
  if (!frame.is_fd && (frame.id & CAN_RTR_FLAG) != 0) {
    out.put('R');
    if (frame.len != 0 && frame.len <= CAN_MAX_DLEN) out.put(kHexUpper[frame.len & 0xFu]);
  } else {
    if (frame.is_fd) {
      out.put('#');
      out.put(kHexUpper[frame.fd_flags & 0xFu]);
    }
    for (std::size_t i = 0; i < len; ++i) out.hex(frame.data[i], 2);
  }
  out.put('\n');
  if (!out.ok) return 0;
  if (out.n < cap) buf[out.n] = '\0';
  return out.n;
}

bool parseCandumpLine(std::string_view line, CandumpRecord& out, const char** error) {
  out = CandumpRecord{};
  while (!line.empty() && (line.back() == '\n' || line.back() == '\r')) line.remove_suffix(1);
  if (line.empty()) return fail(error, "empty line");
  if (line[0] != '(') return fail(error, "expected '(' to start the timestamp");

  // "(seconds.micros)": any number of second digits (candump pads to 10), exactly 6 fraction digits (the
  // canplayer rule that catches logs written as floats).
  std::size_t i = 1;
  std::uint64_t seconds = 0;
  const std::size_t sec_begin = i;
  while (i < line.size() && isDigit(line[i])) {
    seconds = seconds * 10 + static_cast<std::uint64_t>(line[i] - '0');
    if (seconds > kMaxSeconds) return fail(error, "timestamp: seconds out of range");
    ++i;
  }
  if (i == sec_begin) return fail(error, "timestamp: expected digits after '('");
  if (i >= line.size() || line[i] != '.') return fail(error, "timestamp: expected '.' after the seconds");
  ++i;
  std::uint64_t micros = 0;
  const std::size_t frac_begin = i;
  while (i < line.size() && isDigit(line[i])) {
    micros = micros * 10 + static_cast<std::uint64_t>(line[i] - '0');
    ++i;
    if (i - frac_begin > 6) return fail(error, "timestamp: the fraction must have exactly 6 digits");
  }
  if (i - frac_begin != 6) return fail(error, "timestamp: the fraction must have exactly 6 digits");
  if (i >= line.size() || line[i] != ')') return fail(error, "timestamp: expected ')' after the fraction");
  ++i;
  out.frame.time_us = static_cast<std::int64_t>(seconds * 1000000u + micros);

  // Fields are separated by spaces; candump right-aligns names of different lengths with extra spaces.
  const auto skipSpaces = [&] {
    const std::size_t start = i;
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    return i > start;
  };
  const auto token = [&] {
    const std::size_t start = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t') ++i;
    return line.substr(start, i - start);
  };

  if (!skipSpaces()) return fail(error, "expected a space after the timestamp");
  const std::string_view iface = token();
  if (iface.empty()) return fail(error, "missing interface name");
  if (iface.size() >= IFNAMSIZ) return fail(error, "interface name longer than 15 characters");
  std::memcpy(out.iface.data(), iface.data(), iface.size());

  if (!skipSpaces()) return fail(error, "missing frame after the interface name");
  const std::string_view frame_text = token();
  if (frame_text.empty()) return fail(error, "missing frame after the interface name");
  if (!parseFrame(frame_text, out.frame, error)) return false;

  // candump -x appends " R" (received) or " T" (sent by this host).
  skipSpaces();
  if (i < line.size()) {
    const std::string_view extra = token();
    skipSpaces();
    if ((extra != "R" && extra != "T") || i < line.size())
      return fail(error, "unexpected text after the frame (only candump -x's R or T may follow)");
    out.direction = extra[0];
  }
  return true;
}

bool writeCandumpLine(OutputFile& out, const CanFrame& frame, std::string_view iface) {
  char line[kCandumpLineMax];
  const std::size_t n = formatCandumpLine(frame, iface, line, sizeof line);
  if (n == 0) {
    return out.fail("cannot format a frame (interface name '" + std::string(iface) + "', time " +
                    std::to_string(frame.time_us) + " us)");
  }
  return out.write(std::string_view(line, n));
}

// --- CandumpWriter
// ------------------------------------------------------------------------------------------

CandumpWriter::~CandumpWriter() { close(); }

bool CandumpWriter::fail(const char* what) {
  error_ = path_ + ": " + what + ": " + std::strerror(errno);
  return false;
}

bool CandumpWriter::open(const std::string& path) {
  close();
  path_ = path;
  error_.clear();
  lines_ = 0;
  used_ = 0;
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) return fail("cannot create");
  if (!buffer_) buffer_ = std::make_unique<char[]>(kBufferBytes);
  return true;
}

bool CandumpWriter::write(const CanFrame& frame, std::string_view iface) {
  if (fd_ < 0) return false;
  if (kBufferBytes - used_ < kCandumpLineMax && !flush()) return false;
  const std::size_t n = formatCandumpLine(frame, iface, buffer_.get() + used_, kBufferBytes - used_);
  if (n == 0) return false;
  used_ += n;
  ++lines_;
  return true;
}

bool CandumpWriter::flush() {
  if (fd_ < 0) return false;
  std::size_t done = 0;
  while (done < used_) {
    const ssize_t n = ::write(fd_, buffer_.get() + done, used_ - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return fail("write failed");
    }
    done += static_cast<std::size_t>(n);
  }
  used_ = 0;
  return true;
}

bool CandumpWriter::close() {
  if (fd_ < 0) return true;
  bool ok = flush();
  if (::close(fd_) != 0 && ok) ok = fail("close failed");
  fd_ = -1;
  return ok;
}

// --- CandumpReader
// ------------------------------------------------------------------------------------------

CandumpReader::~CandumpReader() { close(); }

void CandumpReader::close() {
  if (file_ != nullptr) std::fclose(file_);
  file_ = nullptr;
}

bool CandumpReader::open(const std::string& path) {
  close();
  path_ = path;
  error_.clear();
  line_number_ = 0;
  dropped_ = 0;
  file_ = std::fopen(path.c_str(), "re");
  if (file_ == nullptr) {
    error_ = path + ": cannot open: " + std::strerror(errno);
    return false;
  }
  return true;
}

void CandumpReader::setError(const char* message) {
  error_ = path_ + ":" + std::to_string(line_number_) + ": " + message;
}

bool CandumpReader::next(CandumpRecord& out) {
  if (file_ == nullptr || failed()) return false;
  for (;;) {
    line_.clear();
    int c = 0;
    bool any = false;
    while ((c = std::fgetc(file_)) != EOF) {
      any = true;
      if (c == '\n') break;
      line_.push_back(static_cast<char>(c));
    }
    if (!any) {
      if (std::ferror(file_) != 0) setError("read error");
      return false;
    }
    ++line_number_;
    std::string_view text(line_);
    if (!text.empty() && text.back() == '\r') text.remove_suffix(1);
    if (text.empty() || text[0] == '#') continue;
    constexpr std::string_view kDrop = "DROPCOUNT: dropped ";
    if (text.substr(0, kDrop.size()) == kDrop) {
      std::size_t i = kDrop.size();
      std::uint64_t n = 0;
      const std::size_t begin = i;
      while (i < text.size() && isDigit(text[i]) && i - begin < 10)
        n = n * 10 + static_cast<unsigned>(text[i++] - '0');
      if (i == begin || i >= text.size() || text[i] != ' ') {
        setError("malformed DROPCOUNT line");
        return false;
      }
      dropped_ += n;
      continue;
    }
    const char* message = nullptr;
    if (!parseCandumpLine(text, out, &message)) {
      setError(message);
      return false;
    }
    return true;
  }
}

std::vector<CandumpRecord> readCandumpLog(const std::string& path) {
  CandumpReader reader;
  if (!reader.open(path)) throw std::runtime_error(reader.error());
  std::vector<CandumpRecord> records;
  CandumpRecord record;
  while (reader.next(record)) records.push_back(record);
  if (reader.failed()) throw std::runtime_error(reader.error());
  return records;
}

}  // namespace gripforce::drv
