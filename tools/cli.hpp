// SPDX-License-Identifier: MIT
#pragma once
// Sub-commands of the offline `gripforce` tool. Each lives in tools/cmd_<name>.cpp and registers itself here.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <ctime>
#include <exception>
#include <string>

#include "drivers/output_file.hpp"

namespace gripforce::cli {

/// Exit code for a bad input file or argument, or an output that cannot be written (a full disk, a target
/// that is not a regular file, standard output closed or full); the message names the file, line or option.
inline constexpr int kExitBadInput = 2;

/// The command line gripforce was started with, each word shell-quoted where needed (main() sets it;
/// reports record it).
[[nodiscard]] inline std::string& invokedCommandLine() {
  static std::string line;
  return line;
}

/// A sub-command's body as its CLI11 callback: an exception becomes "command: what()" on standard error and
/// exit kExitBadInput; a non-zero return is the exit code.
template <typename Run>
void runOrExit(const char* command, Run&& run) {
  int rc = 0;
  try {
    rc = run();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: %s\n", command, e.what());
    rc = kExitBadInput;
  }
  if (rc != 0) throw CLI::RuntimeError(rc);
}

/// The current UTC time as generated files stamp it ("2026-12-23T22:41:07Z").
[[nodiscard]] inline std::string utcTimestamp() {
  char date[32];
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  if (gmtime_r(&now, &tm) == nullptr) return "unknown time";
  std::strftime(date, sizeof date, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return date;
}

/// Writes `text` whole to `path` ('-': standard output) through drv::OutputFile; false, with "command: why"
/// on standard error, if it cannot.
[[nodiscard]] inline bool writeTextOutput(const char* command, const std::string& path,
                                          const std::string& text) {
  drv::OutputFile out;
  if (!out.open(path) || !out.write(text) || !out.commit()) {
    std::fprintf(stderr, "%s: %s\n", command, out.error().c_str());
    return false;
  }
  return true;
}

/// What `gripforce version` prints: version, commit, compiler, library versions (one per line).
[[nodiscard]] std::string versionText();

void addVersionCommand(CLI::App& app);
void addSimCommand(CLI::App& app);
void addImportCommand(CLI::App& app);
void addTrainCommand(CLI::App& app);
void addPredictCommand(CLI::App& app);
void addInspectCommand(CLI::App& app);
void addEvalCommand(CLI::App& app);
void addRetimeCommand(CLI::App& app);
void addIdentifyCommand(CLI::App& app);
void addOffsetCommand(CLI::App& app);

}  // namespace gripforce::cli
