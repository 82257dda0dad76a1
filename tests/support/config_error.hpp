// SPDX-License-Identifier: MIT
#pragma once
// Runs a configuration read and returns the drv::ConfigError message it threw, or "" if it threw nothing.
#include <string>

#include "drivers/config_toml.hpp"

namespace gripforce::test {

template <typename Fn>
std::string configErrorOf(Fn&& fn) {
  try {
    fn();
  } catch (const drv::ConfigError& e) {
    return e.what();
  }
  return "";
}

}  // namespace gripforce::test
