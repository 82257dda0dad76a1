// SPDX-License-Identifier: MIT
#include "daemon/daemon_config.hpp"

#include <net/if.h>

#include "drivers/config_toml.hpp"

namespace gripforce::daemon {
namespace {

DaemonConfig fromTable(drv::ConfigTable root) {
  DaemonConfig c;
  {
    drv::ConfigTable t = root.table("can");
    t.read("interface", c.can.interface);
    if (c.can.interface.empty() || c.can.interface.size() >= IFNAMSIZ) {
      throw drv::ConfigError(t.where("interface") + ": must be 1.." + std::to_string(IFNAMSIZ - 1) +
                             " characters");
    }
    t.read("receive_fd_frames", c.can.receive_fd_frames);
  }
  {
    drv::ConfigTable t = root.table("protocol");
    drv::readProtocolConfig(t, c.protocol);
  }
  {
    drv::ConfigTable t = root.table("estimator");
    c.estimator.kind =
        static_cast<EstimatorChoice>(t.readChoice("kind", {"gp2", "gp3", "gp2ukf", "gp3ukf", "dynamic_ukf"},
                                                  static_cast<std::size_t>(c.estimator.kind)));
    t.read("model_path", c.estimator.model_path);
    t.read("float32_variance", c.estimator.float32_variance);
  }
  {
    drv::ConfigTable t = root.table("loop");
    t.read("control_period_us", c.loop.control_period_us, 100, 100000);
    t.read("deadline_periods", c.loop.deadline_periods, 0.5, 100.0);
    t.read("resync_s", c.loop.resync_s, 0.001, 60.0);
  }
  {
    drv::ConfigTable t = root.table("realtime");
    t.read("lock_memory", c.realtime.lock_memory);
    t.read("prefault_stack_kib", c.realtime.prefault_stack_kib, 0, 8192);
    t.read("priority", c.realtime.priority, 0, 99);
    t.read("cpu", c.realtime.cpu, -1, 1023);
    t.read("required", c.realtime.required);
  }
  {
    drv::ConfigTable t = root.table("statistics");
    t.read("summary_rate_hz", c.statistics.summary_rate_hz, 0.0, 100.0);
    t.read("histogram_max_us", c.statistics.histogram_max_us, 100, 1000000);
  }
  {
    drv::ConfigTable t = root.table("recorder");
    t.read("duration_s", c.recorder.duration_s, 0.0, 600.0);
    t.read("directory", c.recorder.directory);
    t.read("dump_on_fault", c.recorder.dump_on_fault);
    t.read("overrun_burst", c.recorder.overrun_burst, 1, 1000000);
  }
  root.finish();
  return c;
}

}  // namespace

DaemonConfig loadDaemonConfig(const std::string& path) {
  return fromTable(drv::ConfigTable::parseFile(path));
}

DaemonConfig parseDaemonConfig(const std::string& text, const std::string& path) {
  return fromTable(drv::ConfigTable::parseText(text, path));
}

const char* toString(EstimatorChoice choice) {
  switch (choice) {
    case EstimatorChoice::kGp2:
      return "gp2";
    case EstimatorChoice::kGp3:
      return "gp3";
    case EstimatorChoice::kGp2Ukf:
      return "gp2ukf";
    case EstimatorChoice::kGp3Ukf:
      return "gp3ukf";
    case EstimatorChoice::kDynamicUkf:
      return "dynamic_ukf";
  }
  return "?";
}

}  // namespace gripforce::daemon
