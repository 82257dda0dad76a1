// SPDX-License-Identifier: MIT
#pragma once
// gripforced's logging (never on the real-time path: the loop has no spdlog call): the journal when standard
// error is the journal (systemd sets JOURNAL_STREAM to stderr's "device:inode", systemd.exec(5)), with each
// level at its syslog priority and no timestamp of our own (journald stamps every entry); a console sink with
// a timestamp otherwise. Also the link supervisor's messages, as data so that they can be tested.
#include <sys/stat.h>
#include <sys/types.h>

#include <memory>
#include <string>
#include <vector>

#include <spdlog/common.h>
#include <spdlog/logger.h>

#include "drivers/can_error.hpp"
#include "drivers/link_monitor.hpp"

namespace gripforce::daemon {

enum class LogSink : std::uint8_t {
  kConsole,  ///< standard error, a timestamp and the level on every line
  kJournal,  ///< sd_journal_send: the message alone, PRIORITY= from the level
};

/// kJournal if `journal_stream` (the JOURNAL_STREAM variable, may be null) is "DEV:INODE" in decimal and
/// names the file standard error is (`stderr_stat`, from fstat(2); null if that failed), else kConsole. A
/// child that inherited the variable but whose stderr was redirected gets the console, as systemd.exec(5)
/// says.
[[nodiscard]] LogSink selectLogSink(const char* journal_stream, const struct stat* stderr_stat);

/// The syslog priority (LOG_DEBUG..LOG_CRIT, <syslog.h>) of a level: trace and debug LOG_DEBUG, info
/// LOG_INFO, warn LOG_WARNING, err LOG_ERR, critical LOG_CRIT (so start-up failures, logged critical, are in
/// `journalctl -p err`).
[[nodiscard]] int syslogPriority(spdlog::level::level_enum level);

/// The PRIORITY= the journal sink sends for a level (spdlog's systemd sink, its table set from
/// syslogPriority()).
[[nodiscard]] int journalSinkPriority(spdlog::level::level_enum level);

/// The console sink's line layout: ISO time with milliseconds, the level (coloured on a terminal), message.
inline constexpr const char* kConsolePattern = "%Y-%m-%dT%H:%M:%S.%e %^%l%$ %v";

/// A logger named `name` on `sink`; the journal sink sends SYSLOG_IDENTIFIER=name and priorities by
/// syslogPriority().
[[nodiscard]] std::shared_ptr<spdlog::logger> makeLogger(LogSink sink, const std::string& name);

/// selectLogSink() from this process's environment and fd 2, then makeLogger() as spdlog's default logger.
/// Returns the sink chosen.
LogSink setUpLogging(const std::string& name);

/// One message for the log.
struct LogLine {
  spdlog::level::level_enum level = spdlog::level::info;
  std::string text;
};

/// What changed in the link since the last poll, as log lines: down (warn), up again (info), a bus state
/// change (warn; updates last_bus), a bus-off restart request (warn).
[[nodiscard]] std::vector<LogLine> linkChanges(const drv::LinkStatus& status, const std::string& interface,
                                               drv::CanBusState& last_bus);

/// The housekeeping thread's link supervision: open() subscribes and makes the first poll, which only learns
/// the state (presence and bus state; the daemon warns separately if the link is down at start-up), so that
/// a link that was up all along is never reported "up again", nor an error-active bus as a change from
/// "unknown"; poll() returns what changed since (the first poll() also a bus state other than error-active
/// found at open()).
class LinkSupervisor {
 public:
  /// False if netlink is unavailable (error() says why): then nothing is supervised.
  [[nodiscard]] bool open(const std::string& interface, const drv::CanErrorTracker* socket_errors);
  [[nodiscard]] std::vector<LogLine> poll(std::int64_t now_us);
  [[nodiscard]] const std::string& error() const { return monitor_.error(); }

 private:
  drv::LinkMonitor monitor_;
  std::string interface_;
  const drv::CanErrorTracker* socket_errors_ = nullptr;
  drv::CanBusState last_bus_ = drv::CanBusState::kUnknown;
  std::vector<LogLine> pending_;  ///< found by open(), returned by the next poll()
};

}  // namespace gripforce::daemon
