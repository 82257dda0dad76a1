// SPDX-License-Identifier: MIT
#pragma once
// gripforced's configuration: one struct per subsystem, defaults here, unit-suffixed keys in
// config/gripforced.toml (documented key by key there and in docs/daemon.md).
#include <cstddef>
#include <cstdint>
#include <string>

#include "drivers/protocol.hpp"
#include "estimators/dynamic_ukf.hpp"
#include "estimators/gp_predictor.hpp"
#include "estimators/gp_ukf.hpp"
#include "estimators/session_offset.hpp"

namespace gripforce::daemon {

struct CanConfig {
  std::string interface = "can0";  ///< SocketCAN interface the drives and the robot controller share
  bool receive_fd_frames = false;  ///< accept CAN FD frames on the socket (they are counted and ignored)
};

struct EstimatorConfig {
  est::EstimatorKind kind = est::EstimatorKind::kGp2;   ///< which estimator runs (est::toString names)
  std::string model_path = "/etc/gripforce/model.gpm";  ///< frozen GP model (all GP-based estimators)
  /// How σ is computed (est::toString names: "exact", "float32", "grid"; docs/gp.md "Variance modes").
  est::GpVarianceMode variance_mode = est::GpVarianceMode::kExact;
};

struct LoopConfig {
  std::int64_t control_period_us = 1000;  ///< nominal period of the motor cycles [µs]
  double deadline_periods = 1.5;  ///< a cycle still incomplete this long after its first frame is stale
  double resync_s = 0.1;          ///< after this long without any cycle, sequence tracking restarts [s]
};

struct RealtimeConfig {
  bool lock_memory = true;                ///< mlockall(MCL_CURRENT | MCL_FUTURE)
  std::int64_t prefault_stack_kib = 256;  ///< stack touched before the loop so it never page-faults [KiB]
  std::int64_t priority = 80;             ///< SCHED_FIFO priority 1..99; 0 keeps the default scheduler
  std::int64_t cpu = -1;                  ///< CPU the loop thread is pinned to; -1 = no affinity
  bool required = false;                  ///< true: any real-time setting that fails is fatal, not degraded
};

struct StatisticsConfig {
  double summary_rate_hz = 1.0;           ///< rate of the logged summary and of systemd STATUS= [Hz]; 0 = off
  std::int64_t histogram_max_us = 10000;  ///< latency histogram range, 1 µs buckets; larger values overflow
};

struct RecorderConfig {
  double duration_s = 10.0;                       ///< seconds of input and output frames kept in the ring [s]
  std::string directory = "/var/lib/gripforced";  ///< where incident logs are written
  bool dump_on_fault = true;                      ///< write the ring on bus-off and on repeated overruns
  std::int64_t overrun_burst = 10;                ///< this many overruns within one second count as a fault
  double min_interval_s = 10.0;      ///< a dump sooner than this after the previous one is skipped [s]
  std::int64_t max_files = 20;       ///< our dumps kept in `directory`; beyond it the oldest are deleted
  std::int64_t max_total_mib = 200;  ///< our dumps' total size kept in `directory` [MiB]
};

/// Bytes of the flight-recorder ring per frame: a 64-bit stamp and the frame (daemon/flight_recorder.hpp
/// asserts its slot is this size).
inline constexpr std::size_t kRecorderSlotBytes = 8 + sizeof(drv::CanFrame);
/// Largest ring `[recorder] duration_s` may ask for: it is allocated, touched and locked at start-up [MiB].
inline constexpr std::int64_t kRecorderMaxRingMib = 64;

struct DaemonConfig {
  CanConfig can;
  drv::ProtocolConfig protocol;
  EstimatorConfig estimator;
  est::DynamicUkfConfig dynamic_ukf;        ///< [dynamic_ukf]: physical parameters (docs/estimators.md)
  est::GpUkfConfig gp_ukf;                  ///< [gp_ukf]: input noise and force random walk
  est::SessionOffsetConfig session_offset;  ///< [session_offset]: drive-torque offset of this session
  LoopConfig loop;
  RealtimeConfig realtime;
  StatisticsConfig statistics;
  RecorderConfig recorder;
};

/// Frames the flight-recorder ring holds: duration_s of every motor and force frame at the control rate.
[[nodiscard]] std::size_t recorderCapacityFrames(const RecorderConfig& recorder, const LoopConfig& loop);

/// Visits every number of the `[dynamic_ukf]` table as f(key, value&, min, max): the one key list that the
/// parser reads and `gripforce identify` writes (dynamicUkfToml). One set for both jaws (the instrument is
/// symmetric): the keys refer to jaw 0 and the parser copies them to jaw 1. `bounding_enabled`, the one
/// boolean, is handled beside it. Works on a const or a mutable config.
template <typename Config, typename F>
void forEachDynamicUkfNumber(Config& c, F&& f) {
  auto& p = c.jaw[0];
  f("motor_inertia_kg_m2", p.motor_inertia_kg_m2, 1e-9, 1.0);
  f("motor_coulomb_nm", p.motor_coulomb_nm, 0.0, 10.0);
  f("motor_viscous_nm_s", p.motor_viscous_nm_s, 0.0, 10.0);
  f("motor_radius_m", p.motor_radius_m, 1e-4, 0.1);
  f("link_radius_m", p.link_radius_m, 1e-4, 0.1);
  f("link_inertia_kg_m2", p.link_inertia_kg_m2, 1e-9, 1.0);
  f("link_coulomb_nm", p.link_coulomb_nm, 0.0, 10.0);
  f("link_viscous_nm_s", p.link_viscous_nm_s, 0.0, 10.0);
  f("cable_stiffness_n_m", p.cable_stiffness_n_m, 1.0, 1e7);
  f("cable_damping_n_s_m", p.cable_damping_n_s_m, 0.0, 1e6);
  f("coulomb_speed_rad_s", p.coulomb_speed_rad_s, 1e-6, 10.0);
  f("contact_lever_m", p.contact_lever_m, 1e-4, 0.1);
  f("force_direction", p.force_direction, -1.0, 1.0);
  auto& n = c.noise[0];
  f("force_rw_n_per_sqrt_s", n.force_rw_n_per_sqrt_s, 1e-6, 1e3);
  f("motor_pos_meas_rad", n.motor_pos_meas_rad, 1e-9, 1.0);
  f("wrist_motor_coupling", c.wrist_motor_coupling[0], -10.0, 10.0);
  f("torque_sign", c.torque_sign[0], -1.0, 1.0);
  f("bounding_eta", c.bounding.eta, 0.0, 10.0);
  f("bounding_omega", c.bounding.omega, 0.0, 1.0);
  f("bounding_torque_lowpass_s", c.bounding.torque_lowpass_s, 0.0, 10.0);
  f("max_dt_s", c.max_dt_s, 1e-4, 10.0);
}

/// The `[dynamic_ukf]` table of `c` (jaw 0's values, every key of forEachDynamicUkfNumber and
/// bounding_enabled) as TOML text that loadDaemonConfig reads back to the same doubles (17 digits).
[[nodiscard]] std::string dynamicUkfToml(const est::DynamicUkfConfig& c);

/// The `[session_offset]` table of `c` (mode and every key of est::forEachSessionOffsetNumber) as TOML text
/// that loadDaemonConfig reads back to the same doubles (17 digits); `gripforce offset` writes it.
[[nodiscard]] std::string sessionOffsetToml(const est::SessionOffsetConfig& c);

/// Parse a TOML file strictly; throws drv::ConfigError ("file:line:col: key: message").
[[nodiscard]] DaemonConfig loadDaemonConfig(const std::string& path);
/// The same from text (tests).
[[nodiscard]] DaemonConfig parseDaemonConfig(const std::string& text, const std::string& path);

}  // namespace gripforce::daemon
