// SPDX-License-Identifier: MIT
#include "tools/sim/recording_writer.hpp"

#include <algorithm>

#include <fmt/format.h>

#include "drivers/candump_log.hpp"
#include "drivers/output_file.hpp"

namespace gripforce::cli::sim {

namespace {

constexpr const char* kTruthHeader =
    "time_s,seq,"
    "q_m_roll_rad,q_m_wrist_rad,q_m_jaw_l_rad,q_m_jaw_r_rad,"
    "tau_roll_nm,tau_wrist_nm,tau_jaw_l_nm,tau_jaw_r_nm,"
    "roll_rad,wrist_rad,jaw_l_rad,jaw_r_rad,"
    "force_true_l_n,force_true_r_n,force_meas_l_n,force_meas_r_n,contact_force_n\n";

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

bool writeRecording(const SimConfig& config, const RecordingOptions& options, RecordingStats& stats,
                    std::string& error) {
  stats = {};
  if (options.start_time_us < 0) {
    error = "start time must not be negative";
    return false;
  }
  Simulator sim(config);  // validated config: throws std::invalid_argument otherwise
  stats.substeps = sim.effectiveSubsteps();
  // Both files appear together or not at all, and an old recording stays as it was until then.
  drv::OutputFile log;
  drv::OutputFile csv;
  const auto failed = [&error](const drv::OutputFile& f) {
    error = f.error();
    return false;
  };
  if (drv::isStdoutPath(options.log_path)) {
    // A recording is two files (the truth CSV is named after the log): standard output cannot hold both.
    error = "-o -: a recording is a log and its truth CSV beside it; give a file name";
    return false;
  }
  if (!log.open(options.log_path)) return failed(log);
  if (!csv.open(truthPath(options.log_path))) return failed(csv);
  if (!csv.write(kTruthHeader)) return failed(csv);
  const drv::Codec codec;
  std::array<drv::CanFrame, kFramesPerCycle> frames{};
  SimSample s;
  while (sim.next(s)) {
    if (!encodeCycle(s, codec, options.start_time_us, frames)) {
      error = fmt::format("cycle {} (t = {:.3f} s): a value saturated its protocol field", s.cycle, s.time_s);
      return false;
    }
    for (const drv::CanFrame& frame : frames) {
      if (!drv::writeCandumpLine(log, frame, options.interface_name)) return failed(log);
    }
    if (!csv.print(
            "%.3f,%u,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.6f,%.6f,%.6f,%.6f,%.6f\n",
            s.time_s, static_cast<unsigned>(s.sequence), s.motor_position_rad[0], s.motor_position_rad[1],
            s.motor_position_rad[2], s.motor_position_rad[3], s.applied_torque_nm[0], s.applied_torque_nm[1],
            s.applied_torque_nm[2], s.applied_torque_nm[3], s.link_position_rad[0], s.link_position_rad[1],
            s.link_position_rad[2], s.link_position_rad[3], s.true_force_n[0], s.true_force_n[1],
            s.measured_force_n[0], s.measured_force_n[1], s.contact_force_n)) {
      return failed(csv);
    }
    ++stats.cycles;
    stats.frames += frames.size();
    for (std::size_t j = 0; j < 2; ++j)
      stats.max_true_force_n[j] = std::max(stats.max_true_force_n[j], s.true_force_n[j]);
  }
  if (!log.sync()) return failed(log);
  if (!csv.sync()) return failed(csv);
  if (!log.commit()) return failed(log);
  if (!csv.commit()) return failed(csv);
  return true;
}

}  // namespace gripforce::cli::sim
