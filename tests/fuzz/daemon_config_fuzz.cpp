// SPDX-License-Identifier: MIT
// libFuzzer target: gripforced's TOML configuration from text (daemon/daemon_config.hpp parseDaemonConfig:
// toml++ through drivers/config_toml.hpp, then every section's reader and range check). A bad document
// must be refused with drv::ConfigError; any other exception escapes and is reported as a crash.
#include <cstddef>
#include <cstdint>
#include <string>

#include "daemon/daemon_config.hpp"
#include "drivers/config_toml.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    (void)gripforce::daemon::parseDaemonConfig(text, "fuzz.toml");
  } catch (const gripforce::drv::ConfigError&) {
  }
  return 0;
}
