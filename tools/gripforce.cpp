// SPDX-License-Identifier: MIT
// gripforce: the offline tool. Every sub-command registers in tools/cli.hpp.
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "gripforce/version.hpp"
#include "tools/cli.hpp"

namespace {

/// The exit code, unless standard output could not be written (`> /dev/full`, a closed pipe): a report that
/// did not arrive is a failure, never exit 0.
int withStdoutChecked(int rc) {
  if (std::fflush(stdout) != 0 || std::ferror(stdout) != 0) {
    const int err = errno;
    std::fprintf(stderr, "gripforce: cannot write to standard output: %s\n",
                 err != 0 ? std::strerror(err) : "write error");
    return rc != 0 ? rc : gripforce::cli::kExitBadInput;
  }
  return rc;
}

/// The names of a level's commands, "a, b, c" ("" for a command without sub-commands).
std::string commandNames(const CLI::App& level) {
  std::string names;
  for (const CLI::App* sub : level.get_subcommands([](const CLI::App*) { return true; }))
    names += (names.empty() ? "" : ", ") + sub->get_name();
  return names;
}

/// A message naming what is wrong with the command words of argv, with the commands there are: "unknown
/// command 'x'" (at any level: `gripforce x`, `gripforce import x`), "no command given", or an option before
/// the command; "" if a command is named (its options are CLI11's to check) or for --help/--version. CLI11
/// alone would say "A subcommand is required" or "The following argument was not expected".
std::string commandProblem(const CLI::App& app, int argc, char** argv) {
  const CLI::App* level = &app;
  std::string path = "gripforce";
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const std::string names = commandNames(*level);
    if (names.empty()) return "";  // a command's own arguments
    if (arg == "-h" || arg == "--help" || (level == &app && arg == "--version")) return "";
    if (!arg.empty() && arg[0] == '-')
      return path + ": option '" + arg + "' before a command; commands: " + names + " (" + path + " --help)";
    const CLI::App* found = nullptr;
    for (const CLI::App* sub : level->get_subcommands([](const CLI::App*) { return true; }))
      if (sub->get_name() == arg) found = sub;
    if (found == nullptr)
      return path + ": unknown command '" + arg + "'; commands: " + names + " (" + path + " --help)";
    level = found;
    path += " " + arg;
  }
  const std::string names = commandNames(*level);
  return names.empty() ? "" : path + ": no command given; commands: " + names + " (" + path + " --help)";
}

int run(int argc, char** argv) {
  CLI::App app{
      "gripforce: offline tools for sensorless grip force estimation of cable-driven surgical instruments.\n"
      "Run 'gripforce <command> --help' for a command's options."};
  app.require_subcommand(1);
  gripforce::cli::addVersionCommand(app);
  gripforce::cli::addSimCommand(app);
  gripforce::cli::addImportCommand(app);
  gripforce::cli::addTrainCommand(app);
  gripforce::cli::addPredictCommand(app);
  gripforce::cli::addInspectCommand(app);
  gripforce::cli::addEvalCommand(app);
  gripforce::cli::addRetimeCommand(app);
  gripforce::cli::addIdentifyCommand(app);
  gripforce::cli::addOffsetCommand(app);
  app.set_version_flag("--version", std::string("gripforce ") + gripforce::kVersion + " (commit " +
                                        gripforce::kGitCommit + ")");
  if (const std::string problem = commandProblem(app, argc, argv); !problem.empty()) {
    std::fprintf(stderr, "%s\n", problem.c_str());
    return gripforce::cli::kExitBadInput;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::RuntimeError& e) {
    return e.get_exit_code();  // a command's own result (it has printed its message)
  } catch (const CLI::ParseError& e) {
    // --help and --version exit 0; every usage error (unknown option, a value out of range, a missing file)
    // exits with the project's bad-input code, as the commands' own input errors do, not CLI11's 105/106/...
    const int rc = app.exit(e);
    return rc == 0 ? 0 : gripforce::cli::kExitBadInput;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::string& line = gripforce::cli::invokedCommandLine();
  for (int i = 0; i < argc; ++i) {
    const std::string word = argv[i];
    const bool plain = !word.empty() && word.find_first_not_of(
                                            "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                                            "0123456789-_./=,:+@%") == std::string::npos;
    std::string quoted = "'";
    for (const char c : word) quoted += c == '\'' ? std::string("'\\''") : std::string(1, c);
    line += (i > 0 ? " " : "") + (plain ? word : quoted + "'");
  }
  return withStdoutChecked(run(argc, argv));
}
