// SPDX-License-Identifier: MIT
#pragma once
// Sub-commands of the offline `gripforce` tool. Each lives in tools/cmd_<name>.cpp and registers itself here.
#include <CLI/CLI.hpp>
#include <string>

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
