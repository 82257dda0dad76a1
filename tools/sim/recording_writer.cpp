// SPDX-License-Identifier: MIT
#include "tools/sim/recording_writer.hpp"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>

#include <fmt/format.h>

#include "drivers/candump_log.hpp"

namespace gripforce::cli::sim {

namespace {

constexpr const char* kTruthHeader =
    "time_s,seq,"
    "q_m_roll_rad,q_m_wrist_rad,q_m_jaw_l_rad,q_m_jaw_r_rad,"
    "tau_roll_nm,tau_wrist_nm,tau_jaw_l_nm,tau_jaw_r_nm,"
    "roll_rad,wrist_rad,jaw_l_rad,jaw_r_rad,"
    "force_true_l_n,force_true_r_n,force_meas_l_n,force_meas_r_n,contact_force_n\n";

struct FileCloser {
  void operator()(std::FILE* f) const {
    if (f != nullptr) std::fclose(f);
  }
};

}  // namespace

std::string truthPath(const std::string& log_path) { return log_path + ".truth.csv"; }

bool encodeCycle(const SimSample& sample, const drv::Codec& codec, std::int64_t start_time_us,
                 std::array<drv::CanFrame, kFramesPerCycle>& frames) {
  const std::int64_t t0 = start_time_us + static_cast<std::int64_t>(sample.cycle) * 1000;
  bool saturated = false;
  for (std::size_t i = 0; i < drv::kMotorCount; ++i) {
    drv::MotorFeedback m;
    m.motor = static_cast<std::uint8_t>(i);
    m.position_rad = sample.measured_position_rad[i];
    m.torque_nm = sample.measured_torque_nm[i];
    m.sequence = sample.sequence;
    m.status = drv::motor_status::kEnabled;
    saturated |= codec.encodeMotor(m, frames[i]);
    frames[i].time_us = t0 + static_cast<std::int64_t>(i) * kFrameSpacingUs;
  }
  drv::SensorForce f;
  f.force_n = sample.measured_force_n;
  f.sequence = sample.sequence;
  drv::CanFrame& sensor = frames[drv::kMotorCount];
  saturated |= codec.encodeSensor(f, sensor);
  sensor.time_us = t0 + static_cast<std::int64_t>(drv::kMotorCount) * kFrameSpacingUs;
  return !saturated;
}

namespace {
bool writeFiles(const SimConfig& config, const RecordingOptions& options, RecordingStats& stats,
                std::string& error, int& created);
}  // namespace

bool writeRecording(const SimConfig& config, const RecordingOptions& options, RecordingStats& stats,
                    std::string& error) {
  int created = 0;  // 1: the log was created, 2: the truth CSV too
  if (writeFiles(config, options, stats, error, created)) return true;
  // Never leave half a recording that looks like a whole one (but only remove what this call created).
  if (created >= 1) std::remove(options.log_path.c_str());
  if (created >= 2) std::remove(truthPath(options.log_path).c_str());
  return false;
}

namespace {
bool writeFiles(const SimConfig& config, const RecordingOptions& options, RecordingStats& stats,
                std::string& error, int& created) {
  stats = {};
  if (options.start_time_us < 0) {
    error = "start time must not be negative";
    return false;
  }
  Simulator sim(config);  // validated config: throws std::invalid_argument otherwise
  stats.substeps = sim.effectiveSubsteps();
  drv::CandumpWriter log;
  if (!log.open(options.log_path)) {
    error = log.error();
    return false;
  }
  created = 1;
  const std::string csv_path = truthPath(options.log_path);
  std::unique_ptr<std::FILE, FileCloser> csv(std::fopen(csv_path.c_str(), "w"));
  if (!csv) {
    error = fmt::format("{}: {}", csv_path, std::strerror(errno));
    return false;
  }
  created = 2;
  std::fputs(kTruthHeader, csv.get());
  const drv::Codec codec;
  std::array<drv::CanFrame, kFramesPerCycle> frames{};
  SimSample s;
  while (sim.next(s)) {
    if (!encodeCycle(s, codec, options.start_time_us, frames)) {
      error = fmt::format("cycle {} (t = {:.3f} s): a value saturated its protocol field", s.cycle, s.time_s);
      return false;
    }
    for (const drv::CanFrame& frame : frames) {
      if (!log.write(frame, options.interface_name)) {
        error = log.error().empty() ? fmt::format("{}: cannot write frame (interface name '{}')",
                                                  options.log_path, options.interface_name)
                                    : log.error();
        return false;
      }
    }
    std::fprintf(
        csv.get(),
        "%.3f,%u,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.6f,%.6f,%.6f,%.6f,%.6f\n",
        s.time_s, static_cast<unsigned>(s.sequence), s.motor_position_rad[0], s.motor_position_rad[1],
        s.motor_position_rad[2], s.motor_position_rad[3], s.applied_torque_nm[0], s.applied_torque_nm[1],
        s.applied_torque_nm[2], s.applied_torque_nm[3], s.link_position_rad[0], s.link_position_rad[1],
        s.link_position_rad[2], s.link_position_rad[3], s.true_force_n[0], s.true_force_n[1],
        s.measured_force_n[0], s.measured_force_n[1], s.contact_force_n);
    ++stats.cycles;
    stats.frames += frames.size();
    for (std::size_t j = 0; j < 2; ++j)
      stats.max_true_force_n[j] = std::max(stats.max_true_force_n[j], s.true_force_n[j]);
  }
  if (!log.close()) {
    error = log.error();
    return false;
  }
  if (std::ferror(csv.get()) != 0 || std::fclose(csv.release()) != 0) {
    error = fmt::format("{}: write failed: {}", csv_path, std::strerror(errno));
    return false;
  }
  return true;
}

}  // namespace

}  // namespace gripforce::cli::sim
