// SPDX-License-Identifier: MIT
#include <Eigen/Core>
#include <cstdio>

#include "gripforce/version.hpp"
#include "tools/cli.hpp"

namespace gripforce::cli {

void addVersionCommand(CLI::App& app) {
  auto* cmd =
      app.add_subcommand("version", "Print the tool version and the library versions it was built with");
  cmd->callback([] {
    std::printf("gripforce %s\nEigen %d.%d.%d\n", kVersion, EIGEN_WORLD_VERSION, EIGEN_MAJOR_VERSION,
                EIGEN_MINOR_VERSION);
  });
}

}  // namespace gripforce::cli
