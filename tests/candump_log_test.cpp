// SPDX-License-Identifier: MIT
// candump -l log I/O: the exact can-utils 2020.11 format, round trips, and an error with a line number for
// every malformed form. The byte-for-byte comparison with the real candump is in socketcan_vcan_test.cpp.
#include "drivers/candump_log.hpp"

#include <gtest/gtest.h>
#include <linux/can/error.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "support/alloc_counter.hpp"

using gripforce::drv::CandumpReader;
using gripforce::drv::CandumpRecord;
using gripforce::drv::CandumpWriter;
using gripforce::drv::CanFrame;
using gripforce::drv::formatCandumpLine;
using gripforce::drv::kCandumpLineMax;
using gripforce::drv::parseCandumpLine;
using gripforce::drv::readCandumpLog;

namespace {

CanFrame classic(canid_t id, std::initializer_list<std::uint8_t> bytes,
                 std::int64_t time_us = 1700000000123456) {
  CanFrame f;
  f.id = id;
  f.time_us = time_us;
  for (std::uint8_t b : bytes) f.data[f.len++] = b;
  return f;
}

std::string format(const CanFrame& f, std::string_view iface = "vcan0") {
  char buf[kCandumpLineMax];
  const std::size_t n = formatCandumpLine(f, iface, buf, sizeof(buf));
  return std::string(buf, n);
}

void expectSameFrame(const CanFrame& a, const CanFrame& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.len, b.len);
  EXPECT_EQ(a.is_fd, b.is_fd);
  EXPECT_EQ(a.fd_flags, b.fd_flags);
  EXPECT_EQ(a.time_us, b.time_us);
  EXPECT_EQ(a.data, b.data);
}

// A scratch file removed at the end of the test.
class TempFile {
 public:
  TempFile() {
    char name[] = "/tmp/candump_log_test.XXXXXX";
    const int fd = ::mkstemp(name);
    if (fd >= 0) ::close(fd);
    path_ = name;
  }
  ~TempFile() { std::remove(path_.c_str()); }
  [[nodiscard]] const std::string& path() const { return path_; }
  void write(const std::string& text) const { std::ofstream(path_, std::ios::binary) << text; }
  [[nodiscard]] std::string read() const {
    std::ifstream in(path_, std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }

 private:
  std::string path_;
};

}  // namespace

TEST(FormatCandumpLine, classicFrameMatchesCandump) {
  EXPECT_EQ(format(classic(0x123, {0xDE, 0xAD, 0xBE, 0xEF, 0x01, 0x02, 0x03, 0x04})),
            "(1700000000.123456) vcan0 123#DEADBEEF01020304\n");
  EXPECT_EQ(format(classic(0x7, {0x0A})), "(1700000000.123456) vcan0 007#0A\n");
  EXPECT_EQ(format(classic(0x7FF, {})), "(1700000000.123456) vcan0 7FF#\n");
}

TEST(FormatCandumpLine, secondsAreZeroPaddedToTenDigitsAndFractionToSix) {
  EXPECT_EQ(format(classic(0x110, {1}, 5)), "(0000000000.000005) vcan0 110#01\n");
  EXPECT_EQ(format(classic(0x110, {1}, 12000001)), "(0000000012.000001) vcan0 110#01\n");
  EXPECT_EQ(format(classic(0x110, {1}, 12345678901000000)), "(12345678901.000000) vcan0 110#01\n");
}

TEST(FormatCandumpLine, extendedIdHasEightDigits) {
  EXPECT_EQ(format(classic(CAN_EFF_FLAG | 0x1ABCDEF0, {0x11})), "(1700000000.123456) vcan0 1ABCDEF0#11\n");
  EXPECT_EQ(format(classic(CAN_EFF_FLAG | 0x5, {})), "(1700000000.123456) vcan0 00000005#\n");
}

TEST(FormatCandumpLine, remoteRequestPrintsNonzeroDlc) {
  CanFrame f = classic(CAN_RTR_FLAG | 0x123, {});
  EXPECT_EQ(format(f), "(1700000000.123456) vcan0 123#R\n");
  f.len = 4;
  EXPECT_EQ(format(f), "(1700000000.123456) vcan0 123#R4\n");
  f.id = CAN_EFF_FLAG | CAN_RTR_FLAG | 0x12345;
  EXPECT_EQ(format(f), "(1700000000.123456) vcan0 00012345#R4\n");
}

TEST(FormatCandumpLine, errorFrameIdHasEightDigitsWithErrFlag) {
  CanFrame f = classic(CAN_ERR_FLAG | CAN_ERR_BUSOFF, {0, 0, 0, 0, 0, 0, 0, 0});
  EXPECT_EQ(format(f), "(1700000000.123456) vcan0 20000040#0000000000000000\n");
}

TEST(FormatCandumpLine, fdFrameHasDoubleHashAndFlagsNibble) {
  CanFrame f = classic(0x123, {0xAA, 0xBB});
  f.is_fd = true;
  f.fd_flags = CANFD_BRS;
  EXPECT_EQ(format(f), "(1700000000.123456) vcan0 123##1AABB\n");
  f.len = 0;
  f.fd_flags = 0;
  EXPECT_EQ(format(f), "(1700000000.123456) vcan0 123##0\n");
  f.len = 64;
  for (int i = 0; i < 64; ++i) f.data[i] = static_cast<std::uint8_t>(i);
  f.id = CAN_EFF_FLAG | 0x1FFFFFFF;
  f.fd_flags = CANFD_BRS | CANFD_ESI;
  std::string expected = "(1700000000.123456) vcan0 1FFFFFFF##3";
  for (int i = 0; i < 64; ++i) {
    char hex[3];
    std::snprintf(hex, sizeof(hex), "%02X", i);
    expected += hex;
  }
  EXPECT_EQ(format(f), expected + "\n");
  EXPECT_LE(format(f, "abcdefghijklmno").size(), kCandumpLineMax);
}

TEST(FormatCandumpLine, returnsZeroWhenTheBufferIsTooSmall) {
  const CanFrame f = classic(0x123, {1, 2, 3});
  const std::string full = format(f);
  ASSERT_FALSE(full.empty());
  std::vector<char> buf(full.size());
  for (std::size_t cap = 0; cap < full.size(); ++cap)
    EXPECT_EQ(formatCandumpLine(f, "vcan0", buf.data(), cap), 0u);
  // Exactly the line's length fits (no NUL needed).
  EXPECT_EQ(formatCandumpLine(f, "vcan0", buf.data(), full.size()), full.size());
  EXPECT_EQ(std::string(buf.data(), full.size()), full);
}

TEST(FormatCandumpLine, rejectsBadInterfaceNamesAndNegativeTime) {
  char buf[kCandumpLineMax];
  const CanFrame f = classic(0x123, {1});
  EXPECT_EQ(formatCandumpLine(f, "", buf, sizeof(buf)), 0u);
  EXPECT_EQ(formatCandumpLine(f, "abcdefghijklmnop", buf, sizeof(buf)), 0u);  // 16 > IFNAMSIZ - 1
  EXPECT_EQ(formatCandumpLine(f, "vc an0", buf, sizeof(buf)), 0u);
  EXPECT_EQ(formatCandumpLine(classic(0x123, {1}, -1), "vcan0", buf, sizeof(buf)), 0u);
}

TEST(FormatCandumpLine, neverAllocates) {
  char buf[kCandumpLineMax];
  CanFrame f = classic(0x123, {1, 2, 3, 4, 5, 6, 7, 8});
  f.is_fd = true;
  f.len = 64;
  std::size_t total = 0;
  gripforce::test::AllocationScope scope;
  for (int i = 0; i < 1000; ++i) {
    f.time_us += 1000;
    total += formatCandumpLine(f, "vcan0", buf, sizeof(buf));
  }
  EXPECT_EQ(scope.count(), 0u);
  EXPECT_GT(total, 0u);
}

TEST(ParseCandumpLine, roundTripsRandomFramesOfEveryKind) {
  std::mt19937 rng(42);
  const auto u = [&rng](std::uint32_t n) { return static_cast<std::uint32_t>(rng() % n); };
  constexpr std::uint8_t kFdLengths[] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64};
  for (int k = 0; k < 5000; ++k) {
    CanFrame f;
    f.time_us = static_cast<std::int64_t>(rng()) * 1000003 + u(1000000);
    const std::uint32_t kind = u(5);
    if (kind == 0) {  // classic standard
      f.id = u(0x800);
      f.len = static_cast<std::uint8_t>(u(9));
    } else if (kind == 1) {  // classic extended
      f.id = CAN_EFF_FLAG | u(0x20000000);
      f.len = static_cast<std::uint8_t>(u(9));
    } else if (kind == 2) {  // remote request: no payload bytes
      f.id = CAN_RTR_FLAG | (u(2) != 0 ? (CAN_EFF_FLAG | u(0x20000000)) : u(0x800));
      f.len = static_cast<std::uint8_t>(u(9));
    } else if (kind == 3) {  // error frame
      f.id = CAN_ERR_FLAG | u(0x200);
      f.len = CAN_ERR_DLC;
    } else {  // FD
      f.is_fd = true;
      f.id = u(2) != 0 ? (CAN_EFF_FLAG | u(0x20000000)) : u(0x800);
      f.len = kFdLengths[u(16)];
      f.fd_flags = static_cast<std::uint8_t>(u(4));
    }
    if (!f.isRemote())
      for (std::size_t i = 0; i < f.len; ++i) f.data[i] = static_cast<std::uint8_t>(rng());
    const std::string iface = u(2) != 0 ? "vcan0" : "can10";
    const std::string line = format(f, iface);
    ASSERT_FALSE(line.empty());
    CandumpRecord r;
    const char* error = nullptr;
    ASSERT_TRUE(parseCandumpLine(line, r, &error)) << line << ": " << error;
    expectSameFrame(r.frame, f);
    EXPECT_EQ(r.ifaceName(), iface);
    EXPECT_EQ(r.direction, '\0');
    EXPECT_EQ(format(r.frame, r.ifaceName()), line);
  }
}

TEST(ParseCandumpLine, acceptsWhatCanplayerAccepts) {
  CandumpRecord r;
  const char* error = nullptr;
  // lower-case hex, byte separators, CRLF, padded interface names (candump with names of several lengths).
  ASSERT_TRUE(parseCandumpLine("(1.000001)   can0 1ab#de.ad.be.ef\r\n", r, &error)) << error;
  EXPECT_EQ(r.frame.time_us, 1000001);
  EXPECT_EQ(r.ifaceName(), "can0");
  EXPECT_EQ(r.frame.id, 0x1ABu);
  ASSERT_EQ(r.frame.len, 4);
  EXPECT_EQ(r.frame.data[0], 0xDE);
  EXPECT_EQ(r.frame.data[3], 0xEF);
  // candump -x direction marker
  ASSERT_TRUE(parseCandumpLine("(1700000000.000000) vcan0 123#11 T", r, &error)) << error;
  EXPECT_EQ(r.direction, 'T');
  ASSERT_TRUE(parseCandumpLine("(1700000000.000000) vcan0 123#r", r, &error)) << error;
  EXPECT_TRUE(r.frame.isRemote());
  EXPECT_EQ(r.frame.len, 0);
  // an 8-digit ID without the error flag is extended, as in lib.c
  ASSERT_TRUE(parseCandumpLine("(1700000000.000000) vcan0 00000123#", r, &error)) << error;
  EXPECT_EQ(r.frame.id, CAN_EFF_FLAG | 0x123u);
  ASSERT_TRUE(parseCandumpLine("(1700000000.000000) vcan0 20000004#0001000000000000", r, &error)) << error;
  EXPECT_TRUE(r.frame.isError());
  EXPECT_FALSE(r.frame.isExtended());
  EXPECT_EQ(r.frame.data[1], CAN_ERR_CRTL_RX_OVERFLOW);
}

namespace {
struct Malformed {
  const char* line;
  const char* message;
};
// Every malformed form and the message it must give.
const Malformed kMalformed[] = {
    {"1700000000.000000) vcan0 123#11", "expected '(' to start the timestamp"},
    {"() vcan0 123#11", "timestamp: expected digits after '('"},
    {"(1700000000) vcan0 123#11", "timestamp: expected '.' after the seconds"},
    {"(1700000000.00000) vcan0 123#11", "timestamp: the fraction must have exactly 6 digits"},
    {"(1700000000.0000000) vcan0 123#11", "timestamp: the fraction must have exactly 6 digits"},
    {"(1700000000.000000 vcan0 123#11", "timestamp: expected ')' after the fraction"},
    {"(99999999999999999999.000000) vcan0 123#11", "timestamp: seconds out of range"},
    {"(1700000000.000000)vcan0 123#11", "expected a space after the timestamp"},
    {"(1700000000.000000) ", "missing interface name"},
    {"(1700000000.000000) abcdefghijklmnop 123#11", "interface name longer than 15 characters"},
    {"(1700000000.000000) vcan0", "missing frame after the interface name"},
    {"(1700000000.000000) vcan0 ", "missing frame after the interface name"},
    {"(1700000000.000000) vcan0 12#11", "CAN ID: expected 3 or 8 hex digits followed by '#'"},
    {"(1700000000.000000) vcan0 1234#11", "CAN ID: expected 3 or 8 hex digits followed by '#'"},
    {"(1700000000.000000) vcan0 12G#11", "CAN ID: non-hex digit"},
    {"(1700000000.000000) vcan0 1234567G#11", "CAN ID: non-hex digit"},
    {"(1700000000.000000) vcan0 800#11", "CAN ID: standard (3-digit) ID above 0x7FF"},
    {"(1700000000.000000) vcan0 80000123#11", "CAN ID: extended (8-digit) ID above 0x1FFFFFFF"},
    {"(1700000000.000000) vcan0 60000040#00", "CAN ID: error frame ID with RTR/EFF bits"},
    {"(1700000000.000000) vcan0 20000040#R", "error frame cannot be a remote request"},
    {"(1700000000.000000) vcan0 20000040##000", "error frame cannot be a CAN FD frame"},
    {"(1700000000.000000) vcan0 123#R9", "remote request: expected at most one DLC digit 0..8 after 'R'"},
    {"(1700000000.000000) vcan0 123#R44", "remote request: expected at most one DLC digit 0..8 after 'R'"},
    {"(1700000000.000000) vcan0 123##", "CAN FD frame: missing flags digit after '##'"},
    {"(1700000000.000000) vcan0 123##X11", "CAN FD frame: flags must be one hex digit"},
    {"(1700000000.000000) vcan0 123#123", "data: odd number of hex digits"},
    {"(1700000000.000000) vcan0 123#1G", "data: non-hex digit"},
    {"(1700000000.000000) vcan0 123#112233445566778899", "data: more than 8 bytes in a classic frame"},
    {"(1700000000.000000) vcan0 123##0112233445566778899",
     "CAN FD frame: byte count is not a valid CAN FD length"},
    {"(1700000000.000000) vcan0 123#11 X",
     "unexpected text after the frame (only candump -x's R or T may follow)"},
    {"(1700000000.000000) vcan0 123#11 R R",
     "unexpected text after the frame (only candump -x's R or T may follow)"},
    {"", "empty line"},
};
}  // namespace

TEST(ParseCandumpLine, everyMalformedFormGivesItsMessage) {
  for (const Malformed& m : kMalformed) {
    CandumpRecord r;
    const char* error = nullptr;
    EXPECT_FALSE(parseCandumpLine(m.line, r, &error)) << m.line;
    ASSERT_NE(error, nullptr) << m.line;
    EXPECT_STREQ(error, m.message) << m.line;
  }
  // 65 FD bytes
  std::string too_long = "(1700000000.000000) vcan0 123##0";
  for (int i = 0; i < 65; ++i) too_long += "AB";
  CandumpRecord r;
  const char* error = nullptr;
  EXPECT_FALSE(parseCandumpLine(too_long, r, &error));
  EXPECT_STREQ(error, "data: more than 64 bytes in a CAN FD frame");
  EXPECT_FALSE(parseCandumpLine("x", r, nullptr));  // a null error pointer is allowed
}

TEST(CandumpReader, reportsEveryMalformedLineWithPathAndLineNumber) {
  TempFile file;
  for (const Malformed& m : kMalformed) {
    if (m.line[0] == '\0') continue;  // a blank line is a comment in a file
    file.write("# recorded by a test\n(1700000000.000000) vcan0 123#11\n\n" + std::string(m.line) + "\n");
    CandumpReader reader;
    ASSERT_TRUE(reader.open(file.path())) << reader.error();
    CandumpRecord r;
    ASSERT_TRUE(reader.next(r)) << reader.error();
    EXPECT_EQ(reader.lineNumber(), 2u);
    EXPECT_FALSE(reader.next(r));
    EXPECT_TRUE(reader.failed());
    EXPECT_EQ(reader.error(), file.path() + ":4: " + m.message);
    EXPECT_FALSE(reader.next(r)) << "a failed reader stays failed";
    try {
      (void)readCandumpLog(file.path());
      ADD_FAILURE() << "readCandumpLog accepted " << m.line;
    } catch (const std::runtime_error& e) {
      EXPECT_EQ(std::string(e.what()), file.path() + ":4: " + m.message);
    }
  }
}

TEST(CandumpReader, countsDropcountLinesAndSkipsComments) {
  TempFile file;
  file.write(
      "(1700000000.000001) vcan0 110#01\n"
      "DROPCOUNT: dropped 3 CAN frames on 'vcan0' socket (total drops 3)\n"
      "# comment\n"
      "\n"
      "(1700000000.000002) vcan0 111#02\r\n"
      "DROPCOUNT: dropped 1 CAN frame on 'vcan0' socket (total drops 4)\n"
      "(1700000000.000003) vcan1 112#03");  // no final newline
  CandumpReader reader;
  ASSERT_TRUE(reader.open(file.path()));
  std::vector<CandumpRecord> records;
  CandumpRecord r;
  while (reader.next(r)) records.push_back(r);
  EXPECT_FALSE(reader.failed()) << reader.error();
  ASSERT_EQ(records.size(), 3u);
  EXPECT_EQ(reader.droppedFrames(), 4u);
  EXPECT_EQ(reader.lineNumber(), 7u);
  EXPECT_EQ(records[2].frame.id, 0x112u);
  EXPECT_EQ(records[2].ifaceName(), "vcan1");
  EXPECT_EQ(records[1].frame.time_us, 1700000000000002);

  file.write("DROPCOUNT: dropped lots of frames\n");
  ASSERT_TRUE(reader.open(file.path()));
  EXPECT_FALSE(reader.next(r));
  EXPECT_EQ(reader.error(), file.path() + ":1: malformed DROPCOUNT line");
}

TEST(CandumpReader, missingFileIsAnErrorNamingThePath) {
  CandumpReader reader;
  EXPECT_FALSE(reader.open("/nonexistent/dir/x.log"));
  EXPECT_NE(reader.error().find("/nonexistent/dir/x.log: cannot open: No such file"), std::string::npos)
      << reader.error();
  EXPECT_THROW((void)readCandumpLog("/nonexistent/dir/x.log"), std::runtime_error);
}

TEST(CandumpWriter, writesExactlyTheFormattedLinesAndReadsBack) {
  TempFile file;
  std::vector<CanFrame> frames;
  std::string expected;
  // More than one buffer's worth (64 KiB) of FD lines, so flushing in the middle is exercised.
  for (int k = 0; k < 1500; ++k) {
    CanFrame f = classic(static_cast<canid_t>(0x100 + k % 0x700), {}, 1700000000000000 + 1000 * k);
    f.is_fd = (k % 3) == 0;
    f.len = f.is_fd ? 64 : static_cast<std::uint8_t>(k % 9);
    for (std::size_t i = 0; i < f.len; ++i) f.data[i] = static_cast<std::uint8_t>(k + i);
    frames.push_back(f);
    expected += format(f, k % 2 != 0 ? "vcan0" : "vcan1");
  }
  CandumpWriter writer;
  ASSERT_TRUE(writer.open(file.path())) << writer.error();
  for (std::size_t k = 0; k < frames.size(); ++k)
    ASSERT_TRUE(writer.write(frames[k], k % 2 != 0 ? "vcan0" : "vcan1")) << writer.error();
  EXPECT_EQ(writer.linesWritten(), frames.size());
  EXPECT_FALSE(writer.write(frames[0], "bad name with spaces"));
  ASSERT_TRUE(writer.close()) << writer.error();
  EXPECT_FALSE(writer.isOpen());
  EXPECT_GT(expected.size(), CandumpWriter::kBufferBytes);
  EXPECT_EQ(file.read(), expected);

  const std::vector<CandumpRecord> records = readCandumpLog(file.path());
  ASSERT_EQ(records.size(), frames.size());
  for (std::size_t k = 0; k < frames.size(); ++k) {
    expectSameFrame(records[k].frame, frames[k]);
    EXPECT_EQ(records[k].ifaceName(), k % 2 != 0 ? "vcan0" : "vcan1");
  }
}

TEST(CandumpWriter, writeAfterOpenNeverAllocates) {
  TempFile file;
  CandumpWriter writer;
  ASSERT_TRUE(writer.open(file.path()));
  CanFrame f = classic(0x110, {1, 2, 3, 4, 5, 6, 7, 8});
  bool ok = true;
  gripforce::test::AllocationScope scope;
  for (int k = 0; k < 3000; ++k) {  // ~100 KiB: crosses a flush
    f.time_us += 1000;
    ok = writer.write(f, "vcan0") && ok;
  }
  EXPECT_EQ(scope.count(), 0u);
  EXPECT_TRUE(ok);
  EXPECT_TRUE(writer.close());
}

TEST(CandumpWriter, openFailureNamesThePathAndReason) {
  CandumpWriter writer;
  EXPECT_FALSE(writer.open("/nonexistent/dir/out.log"));
  EXPECT_EQ(writer.error(), "/nonexistent/dir/out.log: cannot create: No such file or directory");
  EXPECT_FALSE(writer.write(CanFrame{}, "vcan0"));
}
