// SPDX-License-Identifier: MIT
#include "daemon/daemon_config.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "support/config_error.hpp"

#include "drivers/config_toml.hpp"

using namespace gripforce::daemon;
using gripforce::drv::ConfigError;
namespace est = gripforce::est;

namespace {
using gripforce::test::configErrorOf;
}  // namespace

TEST(DaemonConfig, shippedConfigParsesToTheDefaults) {
  const DaemonConfig c = loadDaemonConfig(std::string(GRIPFORCE_SOURCE_DIR) + "/config/gripforced.toml");
  const DaemonConfig d;
  EXPECT_EQ(c.can.interface, d.can.interface);
  EXPECT_EQ(c.estimator.kind, d.estimator.kind);
  EXPECT_EQ(c.estimator.model_path, d.estimator.model_path);
  EXPECT_EQ(c.estimator.variance_mode, d.estimator.variance_mode);
  EXPECT_EQ(c.loop.control_period_us, d.loop.control_period_us);
  EXPECT_EQ(c.loop.deadline_periods, d.loop.deadline_periods);
  EXPECT_EQ(c.realtime.priority, d.realtime.priority);
  EXPECT_EQ(c.realtime.prefault_stack_kib, d.realtime.prefault_stack_kib);
  EXPECT_EQ(c.statistics.summary_rate_hz, d.statistics.summary_rate_hz);
  EXPECT_EQ(c.recorder.directory, d.recorder.directory);
  EXPECT_EQ(c.recorder.duration_s, d.recorder.duration_s);
  EXPECT_EQ(c.recorder.min_interval_s, d.recorder.min_interval_s);
  EXPECT_EQ(c.recorder.max_files, d.recorder.max_files);
  EXPECT_EQ(c.recorder.max_total_mib, d.recorder.max_total_mib);
  EXPECT_EQ(c.protocol.motor_base_id, d.protocol.motor_base_id);
  EXPECT_EQ(c.protocol.torque_scale_nm, d.protocol.torque_scale_nm);
  EXPECT_EQ(c.session_offset.mode, d.session_offset.mode);
  gripforce::est::forEachSessionOffsetNumber(
      c.session_offset, [&d](const char* key, const double& v, double, double) {
        double want = 0.0;
        gripforce::est::forEachSessionOffsetNumber(d.session_offset,
                                                   [&](const char* k, const double& x, double, double) {
                                                     if (std::string(k) == key) want = x;
                                                   });
        EXPECT_EQ(v, want) << key;
      });
  EXPECT_EQ(c.session_offset.min_cycles_per_direction, d.session_offset.min_cycles_per_direction);
}

TEST(DaemonConfig, sessionOffsetTableRoundTripsAndRejectsABadMode) {
  gripforce::est::SessionOffsetConfig so;
  so.mode = gripforce::est::SessionOffsetMode::kStartup;
  so.reference_offset_nm = {0.0012345678901234567, -0.002};
  so.window_s = 4.5;
  const DaemonConfig c = parseDaemonConfig(sessionOffsetToml(so), "so.toml");
  EXPECT_EQ(c.session_offset.mode, so.mode);
  EXPECT_EQ(c.session_offset.reference_offset_nm, so.reference_offset_nm);
  EXPECT_EQ(c.session_offset.window_s, 4.5);
  const std::string bad =
      configErrorOf([] { (void)parseDaemonConfig("[session_offset]\nmode = \"auto\"\n", "so.toml"); });
  EXPECT_NE(bad.find("mode"), std::string::npos) << bad;
  const std::string range =
      configErrorOf([] { (void)parseDaemonConfig("[session_offset]\nmax_offset_nm = 1.0\n", "so.toml"); });
  EXPECT_NE(range.find("max_offset_nm"), std::string::npos) << range;
  // 3 s at 8 ms is 375 cycles: fewer than 2 × 200 moving cycles could ever be.
  const std::string short_window = configErrorOf([] {
    (void)parseDaemonConfig("[loop]\ncontrol_period_us = 8000\n[session_offset]\nmode = \"startup\"\n",
                            "so.toml");
  });
  EXPECT_NE(short_window.find("window_s: 375 cycles"), std::string::npos) << short_window;
}

TEST(DaemonConfig, emptyFileGivesDefaults) {
  const DaemonConfig c = parseDaemonConfig("", "empty.toml");
  EXPECT_EQ(c.can.interface, "can0");
  EXPECT_EQ(c.estimator.kind, est::EstimatorKind::kGp2);
}

TEST(DaemonConfig, dynamicUkfTomlReadsBackToTheSameValues) {
  // `gripforce identify` writes this table; the parser must read back every key to the same double.
  est::DynamicUkfConfig written;
  double v = 0.123456789012345678;
  forEachDynamicUkfNumber(written, [&v](const char*, double& value, double min, double max) {
    value = min + (max - min) * v;  // inside every key's range, not a round number
    v = std::fmod(v * 7.3 + 0.1, 0.9) + 0.05;
  });
  written.jaw[0].force_direction = -1.0;
  written.torque_sign[0] = -1.0;
  written.bounding.enabled = false;
  const std::string text = dynamicUkfToml(written);
  const DaemonConfig c = parseDaemonConfig(text, "identified.toml");
  int keys = 0;
  forEachDynamicUkfNumber(written, [&](const char* key, const double& value, double, double) {
    double read = 0.0;
    forEachDynamicUkfNumber(c.dynamic_ukf, [&](const char* k, const double& r, double, double) {
      if (std::string(k) == key) read = r;
    });
    EXPECT_EQ(read, value) << key;
    ++keys;
  });
  EXPECT_EQ(keys, 21);
  EXPECT_FALSE(c.dynamic_ukf.bounding.enabled);
  EXPECT_EQ(c.dynamic_ukf.jaw[1].contact_lever_m, written.jaw[0].contact_lever_m);  // both jaws share it
  EXPECT_EQ(c.dynamic_ukf.wrist_motor_coupling[1], written.wrist_motor_coupling[0]);
}

TEST(DaemonConfig, readsEverySection) {
  const DaemonConfig c = parseDaemonConfig(R"(
[can]
interface = "vcan1"
[estimator]
kind = "gp3"
model_path = "/tmp/m.gpm"
variance_mode = "grid"
[loop]
control_period_us = 500
deadline_periods = 2.0
[realtime]
priority = 0
cpu = 1
required = true
[statistics]
summary_rate_hz = 0
[recorder]
duration_s = 1.5
directory = "/tmp/rec"
min_interval_s = 2.5
max_files = 7
max_total_mib = 30
)",
                                           "t.toml");
  EXPECT_EQ(c.can.interface, "vcan1");
  EXPECT_EQ(c.estimator.kind, est::EstimatorKind::kGp3);
  EXPECT_EQ(c.estimator.variance_mode, est::GpVarianceMode::kGrid);
  EXPECT_EQ(c.loop.control_period_us, 500);
  EXPECT_EQ(c.realtime.cpu, 1);
  EXPECT_TRUE(c.realtime.required);
  EXPECT_EQ(c.statistics.summary_rate_hz, 0.0);
  EXPECT_EQ(c.recorder.directory, "/tmp/rec");
  EXPECT_EQ(c.recorder.min_interval_s, 2.5);
  EXPECT_EQ(c.recorder.max_files, 7);
  EXPECT_EQ(c.recorder.max_total_mib, 30);
}

TEST(DaemonConfig, recorderRingOverItsMemoryCapIsRefusedBeforeAllocation) {
  // 600 s at 10 kHz: 36 M frames, gigabytes of locked memory. Refused when read, naming the key.
  const std::string e = configErrorOf([] {
    (void)parseDaemonConfig("[loop]\ncontrol_period_us = 100\n[recorder]\nduration_s = 600\n", "d.toml");
  });
  EXPECT_NE(e.find("d.toml:4:"), std::string::npos) << e;
  EXPECT_NE(e.find("recorder.duration_s: the ring would take"), std::string::npos) << e;
  EXPECT_NE(e.find("(at most " + std::to_string(kRecorderMaxRingMib) + ")"), std::string::npos) << e;
  // The largest ring the cap allows at 1 kHz is accepted, and its size is what the cap says.
  LoopConfig loop;
  RecorderConfig rec;
  rec.duration_s = static_cast<double>(kRecorderMaxRingMib << 20) / kRecorderSlotBytes / 6000.0;
  EXPECT_LE(recorderCapacityFrames(rec, loop) * kRecorderSlotBytes, std::size_t{kRecorderMaxRingMib} << 20);
  const DaemonConfig ok =
      parseDaemonConfig("[recorder]\nduration_s = " + std::to_string(rec.duration_s) + "\n", "d.toml");
  EXPECT_EQ(recorderCapacityFrames(ok.recorder, ok.loop), recorderCapacityFrames(rec, loop));
}

TEST(DaemonConfig, recorderRetentionKeysAreRangeChecked) {
  EXPECT_NE(configErrorOf([] {
              (void)parseDaemonConfig("[recorder]\nmax_files = 0\n", "d.toml");
            }).find("recorder.max_files: must be in [1, 100000]"),
            std::string::npos);
  EXPECT_NE(configErrorOf([] {
              (void)parseDaemonConfig("[recorder]\nmin_interval_s = -1\n", "d.toml");
            }).find("recorder.min_interval_s: must be in"),
            std::string::npos);
  EXPECT_NE(configErrorOf([] {
              (void)parseDaemonConfig("[recorder]\nmax_total_mib = 0\n", "d.toml");
            }).find("recorder.max_total_mib: must be in [1, 1000000]"),
            std::string::npos);
}

TEST(DaemonConfig, errorsNameFileLineAndKey) {
  EXPECT_NE(configErrorOf([] {
              (void)parseDaemonConfig("[loop]\n\ncontrol_period_us = 5\n", "d.toml");
            }).find("d.toml:3:"),
            std::string::npos);
  EXPECT_NE(configErrorOf([] {
              (void)parseDaemonConfig("[loop]\ncontrol_period = 5\n", "d.toml");
            }).find("loop.control_period: unknown key"),
            std::string::npos);
  EXPECT_NE(configErrorOf([] {
              (void)parseDaemonConfig("[estimator]\nkind = \"gp4\"\n", "d.toml");
            }).find("\"gp4\" is not one of"),
            std::string::npos);
  EXPECT_NE(configErrorOf([] {
              (void)parseDaemonConfig("[estimator]\nvariance_mode = \"float64\"\n", "d.toml");
            }).find("\"float64\" is not one of"),
            std::string::npos);
  EXPECT_NE(configErrorOf([] {
              (void)parseDaemonConfig("[estimator]\nfloat32_variance = true\n", "d.toml");
            }).find("replaced by variance_mode = \"float32\""),
            std::string::npos);
  EXPECT_NE(configErrorOf([] {
              (void)parseDaemonConfig("[can]\ninterface = \"a_very_long_interface_name\"\n", "d.toml");
            }).find("can.interface: must be 1..15 characters"),
            std::string::npos);
  EXPECT_NE(configErrorOf([] {
              (void)parseDaemonConfig("[realtime]\npriority = 100\n", "d.toml");
            }).find("realtime.priority: must be in [0, 99]"),
            std::string::npos);
}
