// SPDX-License-Identifier: MIT
#include "daemon/daemon_config.hpp"

#include <net/if.h>

#include <cstdio>
#include <string_view>
#include <vector>

#include "drivers/config_toml.hpp"

namespace gripforce::daemon {
namespace {

DaemonConfig fromTable(drv::ConfigTable root) {
  DaemonConfig c;
  std::string session_offset_where;  // "file:line:col: [session_offset] window_s" for a check after [loop]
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
    std::vector<std::string_view> names;
    std::size_t current = 0;
    for (std::size_t i = 0; i < est::kEstimatorKinds.size(); ++i) {
      names.push_back(est::toString(est::kEstimatorKinds[i]));
      if (est::kEstimatorKinds[i] == c.estimator.kind) current = i;
    }
    c.estimator.kind = est::kEstimatorKinds[t.readChoice("kind", names, current)];
    t.read("model_path", c.estimator.model_path);
    if (t.has("float32_variance"))
      throw drv::ConfigError(t.where("float32_variance") +
                             ": replaced by variance_mode = \"float32\" (or \"exact\", \"grid\")");
    const std::vector<std::string_view> modes = {est::toString(est::GpVarianceMode::kExact),
                                                 est::toString(est::GpVarianceMode::kFloat32),
                                                 est::toString(est::GpVarianceMode::kGrid)};
    const std::size_t mode = t.readChoice("variance_mode", modes, 0);
    if (!est::parseVarianceMode(std::string(modes[mode]), c.estimator.variance_mode))
      throw drv::ConfigError(t.where("variance_mode") + ": unknown variance mode");
  }
  {
    // One set of physical parameters for both jaws (the instrument is symmetric), keys as the struct fields.
    drv::ConfigTable t = root.table("dynamic_ukf");
    forEachDynamicUkfNumber(c.dynamic_ukf, [&t](const char* key, double& value, double min, double max) {
      t.read(key, value, min, max);
    });
    t.read("bounding_enabled", c.dynamic_ukf.bounding.enabled);
    c.dynamic_ukf.jaw[1] = c.dynamic_ukf.jaw[0];
    c.dynamic_ukf.noise[1] = c.dynamic_ukf.noise[0];
    c.dynamic_ukf.wrist_motor_coupling[1] = c.dynamic_ukf.wrist_motor_coupling[0];
    c.dynamic_ukf.torque_sign[1] = c.dynamic_ukf.torque_sign[0];
    if (const std::string why = est::validateDynamicUkfConfig(c.dynamic_ukf); !why.empty()) {
      throw drv::ConfigError(t.where("") + ": " + why);
    }
  }
  {
    drv::ConfigTable t = root.table("gp_ukf");
    t.read("input_sd_position_rad", c.gp_ukf.input_sd[0], 0.0, 1.0);
    t.read("input_sd_torque_nm", c.gp_ukf.input_sd[1], 0.0, 1.0);
    t.read("input_sd_velocity_rad_s", c.gp_ukf.input_sd[2], 0.0, 100.0);
    t.read("input_sd_wrist_rad", c.gp_ukf.input_sd[3], 0.0, 1.0);
    t.read("force_rw_n_per_sqrt_s", c.gp_ukf.force_rw_n_per_sqrt_s, 1e-6, 1e3);
  }
  {
    drv::ConfigTable t = root.table("session_offset");
    const std::vector<std::string_view> modes = {est::toString(est::SessionOffsetMode::kOff),
                                                 est::toString(est::SessionOffsetMode::kFixed),
                                                 est::toString(est::SessionOffsetMode::kStartup)};
    c.session_offset.mode = static_cast<est::SessionOffsetMode>(
        t.readChoice("mode", modes, static_cast<std::size_t>(c.session_offset.mode)));
    est::forEachSessionOffsetNumber(c.session_offset, [&t](const char* key, double& value, double min,
                                                           double max) { t.read(key, value, min, max); });
    t.read("min_cycles_per_direction", c.session_offset.min_cycles_per_direction, 10, 10'000'000);
    if (const std::string why = est::validateSessionOffsetConfig(c.session_offset); !why.empty())
      throw drv::ConfigError(t.where("") + ": " + why);
    session_offset_where = t.where("window_s");
  }
  {
    drv::ConfigTable t = root.table("loop");
    t.read("control_period_us", c.loop.control_period_us, 100, 100000);
    t.read("deadline_periods", c.loop.deadline_periods, 0.5, 100.0);
    t.read("resync_s", c.loop.resync_s, 0.001, 60.0);
  }
  {
    // The start-up window must be able to hold the moving cycles its fit needs, at this control period.
    const double window_cycles =
        c.session_offset.window_s / (static_cast<double>(c.loop.control_period_us) * 1e-6);
    if (c.session_offset.mode == est::SessionOffsetMode::kStartup &&
        window_cycles < 2.0 * static_cast<double>(c.session_offset.min_cycles_per_direction)) {
      char why[200];
      std::snprintf(
          why, sizeof why,
          ": %.0f cycles at [loop] control_period_us = %lld cannot hold min_cycles_per_direction = %lld "
          "moving cycles each way",
          window_cycles, static_cast<long long>(c.loop.control_period_us),
          static_cast<long long>(c.session_offset.min_cycles_per_direction));
      throw drv::ConfigError(session_offset_where + why);
    }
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
    const double ring_mib =
        static_cast<double>(recorderCapacityFrames(c.recorder, c.loop) * kRecorderSlotBytes) / (1 << 20);
    if (ring_mib > static_cast<double>(kRecorderMaxRingMib)) {
      char why[160];
      std::snprintf(why, sizeof(why),
                    ": the ring would take %.0f MiB at control_period_us = %lld (at most %lld)", ring_mib,
                    static_cast<long long>(c.loop.control_period_us),
                    static_cast<long long>(kRecorderMaxRingMib));
      throw drv::ConfigError(t.where("duration_s") + why);
    }
    t.read("min_interval_s", c.recorder.min_interval_s, 0.0, 86400.0);
    t.read("max_files", c.recorder.max_files, 1, 100000);
    t.read("max_total_mib", c.recorder.max_total_mib, 1, 1000000);
  }
  root.finish();
  return c;
}

}  // namespace

std::size_t recorderCapacityFrames(const RecorderConfig& recorder, const LoopConfig& loop) {
  const double cycles_per_s = 1e6 / static_cast<double>(loop.control_period_us);
  const auto frames_per_cycle = static_cast<double>(drv::kMotorCount + drv::kJawCount);
  return static_cast<std::size_t>(recorder.duration_s * cycles_per_s * frames_per_cycle);
}

std::string dynamicUkfToml(const est::DynamicUkfConfig& c) {
  std::string out = "[dynamic_ukf]\n";
  forEachDynamicUkfNumber(c, [&out](const char* key, const double& value, double, double) {
    char line[128];
    std::snprintf(line, sizeof line, "%s = %.17g\n", key, value);
    out += line;
  });
  out += std::string("bounding_enabled = ") + (c.bounding.enabled ? "true" : "false") + "\n";
  return out;
}

std::string sessionOffsetToml(const est::SessionOffsetConfig& c) {
  std::string out = "[session_offset]\n";
  out += std::string("mode = \"") + est::toString(c.mode) + "\"\n";
  est::forEachSessionOffsetNumber(c, [&out](const char* key, const double& value, double, double) {
    char line[128];
    std::snprintf(line, sizeof line, "%s = %.17g\n", key, value);
    out += line;
  });
  out += "min_cycles_per_direction = " + std::to_string(c.min_cycles_per_direction) + "\n";
  return out;
}

DaemonConfig loadDaemonConfig(const std::string& path) {
  return fromTable(drv::ConfigTable::parseFile(path));
}

DaemonConfig parseDaemonConfig(const std::string& text, const std::string& path) {
  return fromTable(drv::ConfigTable::parseText(text, path));
}

}  // namespace gripforce::daemon
