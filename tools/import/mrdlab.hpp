// SPDX-License-Identifier: MIT
#pragma once
// Reader and converter for the MRDLab mis-tool-characterization recordings (da Vinci tool on a test bench;
// ../shared/datasets/mrdlab-mis-tool/README.md). A run is a text file: header lines starting with '%', then
// 10 comma-separated columns at 1 kHz. docs/import.md gives the mapping to the default protocol.
#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace gripforce::cli::mrdlab {

inline constexpr std::size_t kColumns = 10;
inline constexpr double kSpindleRadPerCount = 0.00076699;  ///< CUI encoder, 8192 counts/rev (README col 2)
inline constexpr double kFutekNmPerCount = 0.000039811;    ///< both Futek torque sensors (README cols 3, 6)
inline constexpr double kJawRadPerCount = 0.09 * 3.14159265358979323846 / 180.0;  ///< Maxon 4000 counts/rev

/// One sample of a run, in the file's raw units.
struct Row {
  double time_s = 0.0;               ///< col 1: time [s] (the upstream header says ms; it is s)
  double spindle_counts = 0.0;       ///< col 2: drive spindle encoder [counts]
  double spindle_torque_counts = 0;  ///< col 3: drive spindle torque sensor [counts]
  double current_a = 0.0;            ///< col 4: drive motor measured current [A]
  double jaw_counts = 0.0;           ///< col 5: jaw encoder [counts]
  double jaw_torque_counts = 0.0;    ///< col 6: jaw torque sensor [counts]
  double load_command_a = 0.0;       ///< col 7: jaw-side load motor command [A]
  double drive_command = 0.0;        ///< col 8: drive motor command [-1, 1]
  double gearmotor_counts = 0.0;     ///< col 9: drive motor encoder before the 35:1 gearbox [counts]
  double target_counts = 0.0;        ///< col 10: trajectory target [counts]
};

struct Run {
  std::string path;
  std::vector<std::string> header;  ///< the '%' lines without the '%'
  std::vector<Row> rows;
  std::vector<std::size_t> line_of_row;  ///< 1-based file line of each row (for messages)
};

/// Reads one run. Throws std::runtime_error("path:line: message") on a malformed line (wrong column count,
/// a field that is not a finite number, time not increasing) and "path: message" if it cannot be read or
/// holds no data. `display_name` (default: path) names the file in messages and Run::path, e.g.
/// "archive.tar.xz:folder/23.TXT" for a run extracted to a temporary directory.
[[nodiscard]] Run readRun(const std::string& path, const std::string& display_name = {});

/// The runs of a folder: regular files (never a symbolic link) named like the dataset's runs (digits +
/// ".TXT", any case), sorted by name.
[[nodiscard]] std::vector<std::string> listRuns(const std::string& folder);

enum class TorqueSurrogate : std::uint8_t {
  kCurrent,  ///< measured motor current × torque constant (the sensorless surrogate; default)
  kCommand,  ///< drive command × command full-scale current × torque constant
  kSensor,   ///< the drive spindle torque sensor (a clean reference, not available on a robot)
};

/// Which jaw of the tool the bench drove. A right-jaw run is mirrored into the left jaw's sign convention
/// (every signal negated, as upstream's compileData.m does) and written on the right jaw's frames.
enum class Jaw : std::uint8_t { kLeft = 0, kRight = 1 };

[[nodiscard]] const char* jawName(Jaw jaw);

/// The jaw a folder or archive name says, by the upstream naming (`Tool_4_Maryland_L_2`, `..._R_5`): a part
/// between `_`, `-`, `.` or spaces that is `L`/`left` or `R`/`right` (any case). Empty if the name says
/// neither or both.
[[nodiscard]] std::optional<Jaw> jawFromName(const std::string& name);

/// The jaw a run's header says ("Used left spindle" / "Used right spindle"); empty if it says neither.
/// Upstream warns the header text is partly hand-edited, so this is only a cross-check.
[[nodiscard]] std::optional<Jaw> jawFromHeader(const std::vector<std::string>& header);

struct ImportOptions {
  Jaw jaw = Jaw::kLeft;  ///< the jaw recorded; kRight mirrors every signal (docs/import.md, "Right jaw")
  TorqueSurrogate torque = TorqueSurrogate::kCurrent;
  double lever_arm_m = 0.010;              ///< nominal contact lever arm: force = torque / lever [m]
  double torque_constant_nm_per_a = 0.64;  ///< spindle torque per motor ampere (docs/import.md) [N·m/A]
  double command_current_a = -2.05;        ///< motor current per unit of drive command (docs/import.md) [A]
  double force_sign =
      -1.0;  ///< the left-jaw sensor (and a mirrored right one) reads a resistive grip negative
  std::string interface_name = "vcan0";                ///< interface name on every log line
  std::int64_t start_time_us = 1'700'000'000'000'000;  ///< log time of the run's t = 0 [µs since epoch]
  bool strict_range = false;  ///< a value beyond its protocol field is an error (else: the cycle is left out)
};

/// The converted quantities of one row, in SI units and the left jaw's sign convention (a right-jaw row is
/// mirrored: every signal negated before scaling).
struct Converted {
  double motor_position_rad = 0.0;        ///< jaw motor (spindle) position [rad]
  double motor_torque_nm = 0.0;           ///< the chosen surrogate [N·m]
  std::array<double, 3> surrogates_nm{};  ///< current, command, sensor surrogates [N·m]
  double jaw_rad = 0.0;                   ///< jaw angle truth [rad]
  double jaw_torque_nm = 0.0;             ///< jaw torque sensor [N·m]
  double force_n = 0.0;                   ///< force_sign · jaw torque / lever arm [N]
};

[[nodiscard]] Converted convert(const Row& row, const ImportOptions& options);

struct ImportStats {
  std::uint64_t cycles = 0;
  std::uint64_t frames = 0;
  std::uint64_t gaps = 0;                   ///< time steps > 1.5 ms (kept: the sequence number skips them)
  std::uint64_t out_of_range = 0;           ///< cycles left out: a value beyond its protocol field
  std::size_t first_out_of_range_line = 0;  ///< file line of the first of them (1-based; 0 if none)
};

/// Converts a run to a candump log (default protocol) at log_path and its truth CSV at log_path.truth.csv.
/// Both replace older files together or not at all (drv::OutputFile): on any error the old ones are
/// untouched. Throws std::runtime_error naming the file (and line, for a value that does not fit its protocol
/// field).
ImportStats writeRunLog(const Run& run, const ImportOptions& options, const std::string& log_path);

}  // namespace gripforce::cli::mrdlab
