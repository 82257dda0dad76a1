// SPDX-License-Identifier: MIT
#include <cstdio>
#include <string>

#include "gripforce/version.hpp"
#include "tools/cli.hpp"

namespace gripforce::cli {

std::string versionText() {
  std::string text = std::string("gripforce ") + kVersion + " (commit " + kGitCommit + ")\n";
  text += std::string("compiler: ") + kCompiler + "\n";
  for (const LibraryVersion& lib : kLibraryVersions) {
    text += std::string(lib.name) + " " + (*lib.version != '\0' ? lib.version : "(version unknown)") + "\n";
  }
  return text;
}

void addVersionCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "version",
      "Print the tool version, the git commit it was built from (at configure time), the compiler and the "
      "versions of the libraries it was built with (as found by cmake)");
  cmd->callback([] { std::fputs(versionText().c_str(), stdout); });
}

}  // namespace gripforce::cli
