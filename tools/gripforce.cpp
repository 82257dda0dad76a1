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

/// "unknown command 'x'" and the commands there are, if argv names a command (or an import format, at any
/// level) that does not exist; "" otherwise. CLI11 alone would say "A subcommand is required" or "The
/// following argument was not expected".
std::string unknownCommand(const CLI::App& app, int argc, char** argv) {
  const CLI::App* level = &app;
  std::string path = "gripforce";
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg.empty() || arg[0] == '-') return "";  // options: CLI11's own checks
    const std::vector<const CLI::App*> subs = level->get_subcommands([](const CLI::App*) { return true; });
    if (subs.empty()) return "";  // a command's own positional arguments
    const CLI::App* found = nullptr;
    std::string names;
    for (const CLI::App* sub : subs) {
      if (sub->get_name() == arg) found = sub;
      names += (names.empty() ? "" : ", ") + sub->get_name();
    }
    if (found == nullptr)
      return path + ": unknown command '" + arg + "'; commands: " + names + " (" + path + " --help)";
    level = found;
    path += " " + arg;
  }
  return "";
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
  app.set_version_flag("--version", std::string("gripforce ") + gripforce::kVersion + " (commit " +
                                        gripforce::kGitCommit + ")");
  if (const std::string unknown = unknownCommand(app, argc, argv); !unknown.empty()) {
    std::fprintf(stderr, "%s\n", unknown.c_str());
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

int main(int argc, char** argv) { return withStdoutChecked(run(argc, argv)); }
