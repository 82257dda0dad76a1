// SPDX-License-Identifier: MIT
// gripforce: the offline tool. Every sub-command registers in tools/cli.hpp.
#include <CLI/CLI.hpp>

#include "tools/cli.hpp"

int main(int argc, char** argv) {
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
  CLI11_PARSE(app, argc, argv);
  return 0;
}
