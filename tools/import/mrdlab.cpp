// SPDX-License-Identifier: MIT
#include "tools/import/mrdlab.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string_view>

#include <fmt/format.h>

#include "drivers/candump_log.hpp"
#include "drivers/output_file.hpp"
#include "drivers/protocol.hpp"
#include "tools/evaluation.hpp"

namespace gripforce::cli::mrdlab {

namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front())) != 0) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back())) != 0) s.remove_suffix(1);
  return s;
}

[[noreturn]] void failAt(const std::string& path, std::size_t line, const std::string& message) {
  throw std::runtime_error(fmt::format("{}:{}: {}", path, line, message));
}

}  // namespace

Run readRun(const std::string& file, const std::string& display_name) {
  const std::string& path = display_name.empty() ? file : display_name;
  std::ifstream in(file);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot open", path));
  Run run;
  run.path = path;
  std::string line;
  std::size_t number = 0;
  bool in_data = false;
  while (std::getline(in, line)) {
    ++number;
    const std::string_view text = trim(line);
    if (text.empty()) continue;
    if (text.front() == '%') {
      if (in_data) failAt(path, number, "header line ('%') after the data started");
      run.header.emplace_back(text.substr(1));
      continue;
    }
    in_data = true;
    std::array<double, kColumns> v{};
    std::size_t column = 0;
    std::string_view rest = text;
    while (true) {
      const std::size_t comma = rest.find(',');
      const std::string_view field = trim(rest.substr(0, comma));
      if (column >= kColumns) failAt(path, number, fmt::format("more than {} columns", kColumns));
      double value = 0.0;
      const char* end = field.data() + field.size();
      const auto [ptr, ec] = std::from_chars(field.data(), end, value);
      if (field.empty() || ec != std::errc() || ptr != end || !std::isfinite(value)) {
        failAt(path, number, fmt::format("column {}: '{}' is not a finite number", column + 1, field));
      }
      v[column++] = value;
      if (comma == std::string_view::npos) break;
      rest.remove_prefix(comma + 1);
    }
    if (column != kColumns) failAt(path, number, fmt::format("{} columns, expected {}", column, kColumns));
    const Row row{v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9]};
    if (!run.rows.empty() && !(row.time_s > run.rows.back().time_s)) {
      failAt(path, number,
             fmt::format("time {} s does not increase (previous row: {} s)", row.time_s,
                         run.rows.back().time_s));
    }
    if (run.rows.empty() && row.time_s < 0.0)
      failAt(path, number, fmt::format("negative time {} s", row.time_s));
    run.rows.push_back(row);
    run.line_of_row.push_back(number);
  }
  if (in.bad()) throw std::runtime_error(fmt::format("{}: read error", path));
  if (run.rows.empty()) throw std::runtime_error(fmt::format("{}: no data rows", path));
  return run;
}

std::vector<std::string> listRuns(const std::string& folder) {
  std::vector<std::string> runs;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(folder, ec)) {
    std::error_code entry_ec;  // a link is never followed: its own status, not its target's
    if (!std::filesystem::is_regular_file(entry.symlink_status(entry_ec))) continue;
    const std::string name = entry.path().filename().string();
    const std::size_t dot = name.rfind('.');
    if (dot == std::string::npos || dot == 0) continue;
    std::string ext = name.substr(dot + 1);
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
    const bool digits = std::all_of(name.begin(), name.begin() + static_cast<std::ptrdiff_t>(dot),
                                    [](unsigned char c) { return std::isdigit(c) != 0; });
    if (ext == "txt" && digits) runs.push_back(entry.path().string());
  }
  if (ec) throw std::runtime_error(fmt::format("{}: {}", folder, ec.message()));
  std::sort(runs.begin(), runs.end());
  return runs;
}

const char* jawName(Jaw jaw) { return jaw == Jaw::kRight ? "right" : "left"; }

std::optional<Jaw> jawFromName(const std::string& name) {
  bool left = false;
  bool right = false;
  std::size_t start = 0;
  while (start <= name.size()) {
    const std::size_t end = std::min(name.find_first_of("_-. ", start), name.size());
    std::string part = name.substr(start, end - start);
    std::transform(part.begin(), part.end(), part.begin(), [](unsigned char c) { return std::tolower(c); });
    left |= part == "l" || part == "left";
    right |= part == "r" || part == "right";
    start = end + 1;
  }
  if (left == right) return std::nullopt;  // neither, or both
  return left ? Jaw::kLeft : Jaw::kRight;
}

std::optional<Jaw> jawFromHeader(const std::vector<std::string>& header) {
  for (const std::string& line : header) {
    std::string lower = line;
    std::transform(lower.begin(), lower.end(), lower.begin(),
                   [](unsigned char c) { return std::tolower(c); });
    const bool left = lower.find("used left spindle") != std::string::npos;
    const bool right = lower.find("used right spindle") != std::string::npos;
    if (left != right) return left ? Jaw::kLeft : Jaw::kRight;
  }
  return std::nullopt;
}

Converted convert(const Row& row, const ImportOptions& o) {
  // A right-jaw run is the mirror image of a left one: upstream's compileData.m negates its columns (all but
  // time; the load level of col 7 is kept here, docs/import.md "Right jaw"), which puts it in the left jaw's
  // convention; the left mapping follows. 0 - v, not -v: a raw zero is not made -0.
  const auto mirror = [&o](double v) { return o.jaw == Jaw::kRight ? 0.0 - v : v; };
  Converted c;
  c.motor_position_rad = mirror(row.spindle_counts) * kSpindleRadPerCount;
  c.surrogates_nm = {mirror(row.current_a) * o.torque_constant_nm_per_a,
                     mirror(row.drive_command) * o.command_current_a * o.torque_constant_nm_per_a,
                     mirror(row.spindle_torque_counts) * kFutekNmPerCount};
  c.motor_torque_nm = c.surrogates_nm[static_cast<std::size_t>(o.torque)];
  c.jaw_rad = mirror(row.jaw_counts) * kJawRadPerCount;
  c.jaw_torque_nm = mirror(row.jaw_torque_counts) * kFutekNmPerCount;
  c.force_n = o.force_sign * c.jaw_torque_nm / o.lever_arm_m;
  return c;
}

ImportStats writeRunLog(const Run& run, const ImportOptions& o, const std::string& log_path) {
  if (!(o.lever_arm_m > 0.0)) throw std::runtime_error("lever arm must be positive");
  if (o.start_time_us < 0 || o.start_time_us > kMaxReplayTimeUs)
    throw std::runtime_error(
        fmt::format("start time {} us is outside 0 .. {} us", o.start_time_us, kMaxReplayTimeUs));
  // Both files appear together or not at all; an old log and CSV stay as they were until then.
  drv::OutputFile log;
  drv::OutputFile csv;
  const auto check = [](bool ok, const drv::OutputFile& f) {
    if (!ok) throw std::runtime_error(f.error());
  };
  if (drv::isStdoutPath(log_path))  // the truth CSV is named after the log: standard output cannot hold both
    throw std::runtime_error("-o -: an imported run is a log and its truth CSV beside it; give a file name");
  check(log.open(log_path), log);
  check(csv.open(log_path + ".truth.csv"), csv);
  const auto side = static_cast<std::size_t>(o.jaw);  // 0 left, 1 right: the protocol's jaw order
  const char* const s = o.jaw == Jaw::kRight ? "r" : "l";
  check(csv.print(
            "time_s,seq,q_m_jaw_%s_rad,tau_jaw_%s_nm,tau_current_nm,tau_command_nm,tau_sensor_nm,jaw_%s_rad,"
            "jaw_torque_nm,force_true_l_n,force_true_r_n,load_command_a\n",
            s, s, s),
        csv);
  const drv::Codec codec;
  const std::size_t jaw_motor = codec.config().instrument.jaw_motor[side];
  ImportStats stats;
  std::int64_t previous_cycle = -1;
  for (std::size_t i = 0; i < run.rows.size(); ++i) {
    const Row& row = run.rows[i];
    const Converted c = convert(row, o);
    // A log time the offline tools can hold (int64 µs in the log, ns in the replay), checked in double
    // before any integer arithmetic so that no time overflows.
    const double t0_exact_us = static_cast<double>(o.start_time_us) + row.time_s * 1e6;
    if (!(row.time_s >= 0.0) || !(t0_exact_us <= static_cast<double>(kMaxReplayTimeUs))) {
      failAt(run.path, run.line_of_row[i],
             fmt::format("time {:.6g} s is outside 0 .. {:.6g} s after the log start (--start-time-s)",
                         row.time_s, static_cast<double>(kMaxReplayTimeUs - o.start_time_us) * 1e-6));
    }
    // The bench's own clock gives the cycle: a lost sample shows as a sequence gap, never as shifted time.
    const std::int64_t cycle = std::llround(row.time_s * 1000.0);
    if (cycle <= previous_cycle) {
      failAt(run.path, run.line_of_row[i], fmt::format("time {} s repeats a 1 ms cycle", row.time_s));
    }
    if (previous_cycle >= 0 && cycle - previous_cycle > 1) ++stats.gaps;
    previous_cycle = cycle;
    const auto sequence = static_cast<std::uint8_t>(cycle & 0xFF);
    const std::int64_t t0 = o.start_time_us + std::llround(row.time_s * 1e6);
    bool saturated = false;
    std::array<drv::CanFrame, drv::kMotorCount + 1> frames{};
    for (std::size_t m = 0; m < drv::kMotorCount; ++m) {
      drv::MotorFeedback fb;
      fb.motor = static_cast<std::uint8_t>(m);
      fb.sequence = sequence;
      if (m == jaw_motor) {
        fb.position_rad = c.motor_position_rad;
        fb.torque_nm = c.motor_torque_nm;
        fb.status = drv::motor_status::kEnabled;
      }  // other drives do not exist on the bench: position 0, torque 0, status 0 (not enabled)
      saturated |= codec.encodeMotor(fb, frames[m]);
      frames[m].time_us = t0 + static_cast<std::int64_t>(m) * 125;
    }
    drv::SensorForce force;
    force.force_n = {0.0, 0.0};  // one jaw on the bench; the other jaw's force is 0 (docs/import.md)
    force.force_n[side] = c.force_n;
    force.sequence = sequence;
    saturated |= codec.encodeSensor(force, frames[drv::kMotorCount]);
    frames[drv::kMotorCount].time_us = t0 + static_cast<std::int64_t>(drv::kMotorCount) * 125;
    if (saturated) {
      // Never a clipped value in the log: strict mode stops, otherwise the cycle is left out of log and CSV
      // (consumers see a sequence gap, as for a lost sample) and counted for the caller's warning.
      if (o.strict_range) {
        failAt(run.path, run.line_of_row[i],
               fmt::format("a value does not fit its protocol field (position {:.6f} rad, torque {:.6f} N·m, "
                           "force {:.4f} N)",
                           c.motor_position_rad, c.motor_torque_nm, c.force_n));
      }
      if (stats.out_of_range == 0) stats.first_out_of_range_line = run.line_of_row[i];
      ++stats.out_of_range;
      continue;
    }
    for (const drv::CanFrame& frame : frames) check(drv::writeCandumpLine(log, frame, o.interface_name), log);
    // The other jaw's truth is NaN: the bench has one jaw, and a 0 would read as a measured zero force.
    std::array<std::array<char, 32>, 2> truth{};  // left, right: "%.9g" of the force or "nan"
    for (std::size_t j = 0; j < 2; ++j) {
      if (j == side) {
        std::snprintf(truth[j].data(), truth[j].size(), "%.9g", c.force_n);
      } else {
        std::snprintf(truth[j].data(), truth[j].size(), "nan");
      }
    }
    check(csv.print("%.3f,%u,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%s,%s,%.9g\n", row.time_s,
                    static_cast<unsigned>(sequence), c.motor_position_rad, c.motor_torque_nm,
                    c.surrogates_nm[0], c.surrogates_nm[1], c.surrogates_nm[2], c.jaw_rad, c.jaw_torque_nm,
                    truth[0].data(), truth[1].data(), row.load_command_a),
          csv);
    ++stats.cycles;
    stats.frames += drv::kMotorCount + 1;
  }
  check(log.sync(), log);
  check(csv.sync(), csv);
  check(log.commit(), log);
  check(csv.commit(), csv);
  return stats;
}

}  // namespace gripforce::cli::mrdlab
