// SPDX-License-Identifier: MIT
#include "daemon/logging.hpp"

#include <syslog.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>

#include <spdlog/fmt/fmt.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/sinks/systemd_sink.h>
#include <spdlog/spdlog.h>

namespace gripforce::daemon {
namespace {

/// spdlog's journal sink with this file's level → priority map (one fact, one place: syslogPriority), the
/// message alone as MESSAGE= (no pattern: journald adds the time, PRIORITY= carries the level).
class JournalSink final : public spdlog::sinks::systemd_sink_mt {
 public:
  explicit JournalSink(const std::string& ident)
      : spdlog::sinks::systemd_sink_mt(ident, /*enable_formatting=*/false) {
    for (std::size_t l = 0; l < syslog_levels_.size(); ++l)
      syslog_levels_[l] = syslogPriority(static_cast<spdlog::level::level_enum>(l));
  }
  /// The PRIORITY= this sink sends for a level.
  [[nodiscard]] int priorityOf(spdlog::level::level_enum level) { return syslog_level(level); }
};

/// A decimal number filling [begin, end) exactly.
bool parseDecimal(const char* begin, const char* end, unsigned long long& out) {
  if (begin == end || *begin < '0' || *begin > '9') return false;
  errno = 0;
  char* stop = nullptr;
  out = std::strtoull(begin, &stop, 10);
  return errno == 0 && stop == end;
}

}  // namespace

LogSink selectLogSink(const char* journal_stream, const struct stat* stderr_stat) {
  if (journal_stream == nullptr || stderr_stat == nullptr) return LogSink::kConsole;
  const char* colon = journal_stream;
  while (*colon != '\0' && *colon != ':') ++colon;
  if (*colon != ':') return LogSink::kConsole;
  const char* end = colon + 1;
  while (*end != '\0') ++end;
  unsigned long long dev = 0;
  unsigned long long ino = 0;
  if (!parseDecimal(journal_stream, colon, dev) || !parseDecimal(colon + 1, end, ino))
    return LogSink::kConsole;
  const bool same = static_cast<unsigned long long>(stderr_stat->st_dev) == dev &&
                    static_cast<unsigned long long>(stderr_stat->st_ino) == ino;
  return same ? LogSink::kJournal : LogSink::kConsole;
}

int syslogPriority(spdlog::level::level_enum level) {
  switch (level) {
    case spdlog::level::trace:
    case spdlog::level::debug:
      return LOG_DEBUG;
    case spdlog::level::info:
      return LOG_INFO;
    case spdlog::level::warn:
      return LOG_WARNING;
    case spdlog::level::err:
      return LOG_ERR;
    case spdlog::level::critical:
      return LOG_CRIT;
    case spdlog::level::off:
    case spdlog::level::n_levels:
      break;
  }
  return LOG_INFO;
}

int journalSinkPriority(spdlog::level::level_enum level) {
  return JournalSink("gripforced").priorityOf(level);
}

std::shared_ptr<spdlog::logger> makeLogger(LogSink sink, const std::string& name) {
  if (sink == LogSink::kJournal)
    return std::make_shared<spdlog::logger>(name, std::make_shared<JournalSink>(name));
  auto console = std::make_shared<spdlog::sinks::stderr_color_sink_mt>();
  console->set_pattern(kConsolePattern);
  return std::make_shared<spdlog::logger>(name, std::move(console));
}

LogSink setUpLogging(const std::string& name) {
  struct stat st {};
  const bool have_stat = ::fstat(STDERR_FILENO, &st) == 0;
  const LogSink sink = selectLogSink(std::getenv("JOURNAL_STREAM"), have_stat ? &st : nullptr);
  spdlog::set_default_logger(makeLogger(sink, name));
  return sink;
}

std::vector<LogLine> linkChanges(const drv::LinkStatus& st, const std::string& interface,
                                 drv::CanBusState& last_bus) {
  std::vector<LogLine> lines;
  if (st.went_down)
    lines.push_back(
        {spdlog::level::warn,
         fmt::format("link: {} went down or away; the loop re-opens it when it is back", interface)});
  if (st.came_up) lines.push_back({spdlog::level::info, fmt::format("link: {} is up again", interface)});
  if (st.bus != last_bus) {
    lines.push_back({spdlog::level::warn, fmt::format("link: bus state {} -> {} (tx errors {}, rx errors {})",
                                                      drv::toString(last_bus), drv::toString(st.bus),
                                                      st.tx_errors, st.rx_errors)});
    last_bus = st.bus;
  }
  if (st.restart_requested)
    lines.push_back({spdlog::level::warn, "link: bus-off: controller restart requested (restart-ms is 0)"});
  return lines;
}

bool LinkSupervisor::open(const std::string& interface, const drv::CanErrorTracker* socket_errors) {
  interface_ = interface;
  socket_errors_ = socket_errors;
  drv::LinkMonitorConfig config;
  config.interface = interface;
  if (!monitor_.open(config)) return false;
  const drv::LinkStatus& first = monitor_.poll(0, socket_errors_);  // learns; "came up" here is no news
  last_bus_ = first.bus;
  if (first.bus != drv::CanBusState::kUnknown && first.bus != drv::CanBusState::kErrorActive) {
    pending_.push_back({spdlog::level::warn,
                        fmt::format("link: {} bus state {} at start-up (tx errors {}, rx "
                                    "errors {})",
                                    interface_, drv::toString(first.bus), first.tx_errors, first.rx_errors)});
  }
  return true;
}

std::vector<LogLine> LinkSupervisor::poll(std::int64_t now_us) {
  std::vector<LogLine> lines = std::move(pending_);
  pending_.clear();
  for (LogLine& l : linkChanges(monitor_.poll(now_us, socket_errors_), interface_, last_bus_))
    lines.push_back(std::move(l));
  return lines;
}

}  // namespace gripforce::daemon
