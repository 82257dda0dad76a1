// SPDX-License-Identifier: MIT
// daemon/logging: the sink follows JOURNAL_STREAM and standard error's device and inode (systemd.exec(5)),
// levels map to syslog priorities (start-up failures, logged critical, pass `journalctl -p err`), and the
// link supervisor never reports a link that was up all along as "up again". Sending to journald itself needs
// a running journald and is not tested here.
#include "daemon/logging.hpp"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <syslog.h>
#include <unistd.h>

#include <string>

namespace gd = gripforce::daemon;
namespace drv = gripforce::drv;

namespace {

struct stat statOf(dev_t dev, ino_t ino) {
  struct stat st {};
  st.st_dev = dev;
  st.st_ino = ino;
  return st;
}

}  // namespace

TEST(LogSink, journalWhenJournalStreamNamesStderr) {
  const struct stat st = statOf(25, 123456);
  EXPECT_EQ(gd::selectLogSink("25:123456", &st), gd::LogSink::kJournal);
}

TEST(LogSink, consoleWhenJournalStreamNamesAnotherFile) {
  const struct stat st = statOf(25, 123456);
  EXPECT_EQ(gd::selectLogSink("25:123457", &st), gd::LogSink::kConsole)
      << "other inode: stderr was redirected";
  EXPECT_EQ(gd::selectLogSink("26:123456", &st), gd::LogSink::kConsole) << "other device";
}

TEST(LogSink, consoleWithoutJournalStreamOrStderr) {
  const struct stat st = statOf(25, 123456);
  EXPECT_EQ(gd::selectLogSink(nullptr, &st), gd::LogSink::kConsole);
  EXPECT_EQ(gd::selectLogSink("25:123456", nullptr), gd::LogSink::kConsole) << "fstat(2) failed";
}

TEST(LogSink, consoleWhenJournalStreamIsMalformed) {
  const struct stat st = statOf(25, 123456);
  for (const char* bad : {"", ":", "25", "25:", ":123456", "25:123456x", "x25:123456", "25 :123456",
                          "-25:123456", "25:123456:1", "99999999999999999999999:123456"}) {
    EXPECT_EQ(gd::selectLogSink(bad, &st), gd::LogSink::kConsole) << "'" << bad << "'";
  }
}

TEST(LogSink, realStderrStatMatchesItsOwnDeviceAndInode) {
  // What systemd does: JOURNAL_STREAM from the stream's own fstat. Here with a file as "stderr".
  char name[] = "/tmp/gripforce-logging-XXXXXX";
  const int fd = ::mkstemp(name);
  ASSERT_GE(fd, 0);
  struct stat st {};
  ASSERT_EQ(::fstat(fd, &st), 0);
  const std::string stream =
      std::to_string(static_cast<unsigned long long>(st.st_dev)) + ":" + std::to_string(st.st_ino);
  EXPECT_EQ(gd::selectLogSink(stream.c_str(), &st), gd::LogSink::kJournal);
  ::close(fd);
  ::unlink(name);
}

TEST(SyslogPriority, levelsMapToTheirPriorities) {
  EXPECT_EQ(gd::syslogPriority(spdlog::level::trace), LOG_DEBUG);
  EXPECT_EQ(gd::syslogPriority(spdlog::level::debug), LOG_DEBUG);
  EXPECT_EQ(gd::syslogPriority(spdlog::level::info), LOG_INFO);
  EXPECT_EQ(gd::syslogPriority(spdlog::level::warn), LOG_WARNING);
  EXPECT_EQ(gd::syslogPriority(spdlog::level::err), LOG_ERR);
  EXPECT_EQ(gd::syslogPriority(spdlog::level::critical), LOG_CRIT);
}

TEST(SyslogPriority, journalSinkSendsTheMappedPriorities) {
  for (const auto level : {spdlog::level::trace, spdlog::level::debug, spdlog::level::info,
                           spdlog::level::warn, spdlog::level::err, spdlog::level::critical}) {
    EXPECT_EQ(gd::journalSinkPriority(level), gd::syslogPriority(level))
        << spdlog::level::to_string_view(level).data();
  }
}

TEST(SyslogPriority, startUpFailuresPassJournalctlPriorityErr) {
  // `journalctl -p err` shows priorities 0..3: the daemon logs start-up failures as critical.
  EXPECT_LE(gd::syslogPriority(spdlog::level::critical), LOG_ERR);
  EXPECT_LE(gd::syslogPriority(spdlog::level::err), LOG_ERR);
  EXPECT_GT(gd::syslogPriority(spdlog::level::warn), LOG_ERR);
}

TEST(Logger, consoleLoggerWritesToStderrWithTimestampAndLevel) {
  // The console sink's lines carry time and level; the journal's carry neither (no pattern).
  auto logger = gd::makeLogger(gd::LogSink::kConsole, "gripforced-test");
  ASSERT_NE(logger, nullptr);
  ASSERT_EQ(logger->sinks().size(), 1u);
  testing::internal::CaptureStderr();
  logger->error("model: cannot open x");
  logger->flush();
  const std::string out = testing::internal::GetCapturedStderr();
  EXPECT_NE(out.find("error"), std::string::npos) << out;
  EXPECT_NE(out.find("model: cannot open x"), std::string::npos) << out;
  EXPECT_EQ(out.find("T"), 10u) << "ISO date and time first: " << out;
}

TEST(LinkChanges, eachChangeIsOneLineAtItsLevel) {
  drv::LinkStatus st;
  drv::CanBusState last = drv::CanBusState::kErrorActive;
  st.bus = drv::CanBusState::kErrorActive;
  EXPECT_TRUE(gd::linkChanges(st, "can0", last).empty()) << "nothing changed";
  st.came_up = true;
  auto lines = gd::linkChanges(st, "can0", last);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(lines[0].level, spdlog::level::info);
  EXPECT_EQ(lines[0].text, "link: can0 is up again");
  st.came_up = false;
  st.went_down = true;
  st.bus = drv::CanBusState::kBusOff;
  lines = gd::linkChanges(st, "can0", last);
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines[0].level, spdlog::level::warn);
  EXPECT_NE(lines[0].text.find("went down"), std::string::npos);
  EXPECT_NE(lines[1].text.find("error-active -> bus-off"), std::string::npos) << lines[1].text;
  EXPECT_EQ(last, drv::CanBusState::kBusOff);
}

TEST(LinkSupervisor, linkUpFromTheStartIsNeverReportedUpAgain) {
  // The loopback interface is up all along: the first poll that finds it up must not become "up again".
  gd::LinkSupervisor link;
  ASSERT_TRUE(link.open("lo", nullptr)) << link.error();
  for (int i = 0; i < 3; ++i) {
    const auto lines = link.poll(100000 * (i + 1));
    for (const auto& l : lines) ADD_FAILURE() << "poll " << i << ": " << l.text;
  }
}
