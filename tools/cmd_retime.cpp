// SPDX-License-Identifier: MIT
// gripforce retime: rewrite a candump log's timestamps for paced replay (canplayer -I) on slow interfaces.
// Cycle k of the input (its motor frames) is placed at start + k·period; the frames of one cycle keep their
// order, spread by --frame-spacing-us. Frames other than motor frames can be dropped (--motor-only): the
// daemon needs only those, and a smaller load keeps a slow vcan (User-Mode Linux) from dropping frames.
#include <cstdio>
#include <memory>
#include <string>

#include "drivers/candump_log.hpp"
#include "drivers/output_file.hpp"
#include "drivers/protocol.hpp"
#include "tools/cli.hpp"
#include "tools/evaluation.hpp"

namespace gripforce::cli {
namespace {

struct RetimeOptions {
  std::string input;
  std::string output;
  std::int64_t period_us = 1000;  ///< the daemon's control period (1 kHz); slow vcan replays pass more
  std::int64_t frame_spacing_us = 100;
  bool motor_only = false;
  double start_s = -1.0;
};

int runRetime(const RetimeOptions& o) {
  if (const std::string problem = drv::outputProblem(o.output, {o.input}); !problem.empty()) {
    std::fprintf(stderr, "retime: %s\n", problem.c_str());
    return kExitBadInput;
  }
  const std::vector<drv::CandumpRecord> records = drv::readCandumpLog(o.input);
  const drv::Codec codec;
  if (o.frame_spacing_us * static_cast<std::int64_t>(drv::kMotorCount + 1) >= o.period_us) {
    std::fprintf(stderr, "retime: --frame-spacing-us %lld: a cycle's frames must fit in --period-us %lld\n",
                 static_cast<long long>(o.frame_spacing_us), static_cast<long long>(o.period_us));
    return kExitBadInput;
  }
  drv::OutputFile out;  // the old output stays as it was unless the whole new log is written
  if (!out.open(o.output)) {
    std::fprintf(stderr, "retime: %s\n", out.error().c_str());
    return kExitBadInput;
  }
  const std::int64_t start_us = o.start_s >= 0 ? static_cast<std::int64_t>(o.start_s * 1e6)
                                               : (records.empty() ? 0 : records[0].frame.time_us);
  // A new cycle starts whenever a motor frame's sequence differs from the previous motor frame's.
  std::int64_t cycle = -1;
  int last_seq = -1;
  std::int64_t in_cycle = 0;
  std::uint64_t written = 0;
  for (const drv::CandumpRecord& r : records) {
    drv::MotorFeedback m;
    const bool is_motor = codec.decodeMotor(r.frame, m) == drv::DecodeStatus::kOk;
    if (is_motor && m.sequence != last_seq) {
      ++cycle;
      in_cycle = 0;
      last_seq = m.sequence;
    }
    if (!is_motor && o.motor_only) continue;
    if (cycle < 0) continue;  // frames before the first cycle have no place
    drv::CanFrame f = r.frame;
    // Checked in double first: a long log from a late start must be an error, not a signed overflow.
    const double t_exact_us = static_cast<double>(start_us) + static_cast<double>(cycle) * o.period_us +
                              static_cast<double>(in_cycle) * o.frame_spacing_us;
    if (!(t_exact_us <= static_cast<double>(kMaxReplayTimeUs))) {
      std::fprintf(
          stderr, "retime: cycle %lld would be at %.3f s, beyond the offline tools' clock (%.3f s)\n",
          static_cast<long long>(cycle), t_exact_us * 1e-6, static_cast<double>(kMaxReplayTimeUs) * 1e-6);
      return kExitBadInput;
    }
    f.time_us = start_us + cycle * o.period_us + in_cycle * o.frame_spacing_us;
    ++in_cycle;
    if (!drv::writeCandumpLine(out, f, r.ifaceName())) {
      std::fprintf(stderr, "retime: %s\n", out.error().c_str());
      return kExitBadInput;
    }
    ++written;
  }
  if (!out.commit()) {
    std::fprintf(stderr, "retime: %s\n", out.error().c_str());
    return kExitBadInput;
  }
  // The summary goes to standard error when the log itself goes to standard output (-o -).
  std::fprintf(drv::isStdoutPath(o.output) ? stderr : stdout,
               "retime: %s -> %s: %lld cycles, %llu frames, period %lld us\n", o.input.c_str(),
               o.output.c_str(), static_cast<long long>(cycle + 1), static_cast<unsigned long long>(written),
               static_cast<long long>(o.period_us));
  return 0;
}

}  // namespace

void addRetimeCommand(CLI::App& app) {
  auto o = std::make_shared<RetimeOptions>();
  auto* cmd =
      app.add_subcommand("retime", "Rewrite a candump log's timestamps for paced replay with canplayer -I");
  cmd->add_option("log", o->input, "Input candump -l log")->required()->check(CLI::ExistingFile);
  cmd->add_option("-o,--output", o->output,
                  "Output candump -l log ('-': standard output); never one of the inputs")
      ->required();
  cmd->add_option("--period-us", o->period_us,
                  "Time between cycles in the output [us] (default: the 1 kHz control period; a slow vcan "
                  "replay needs more, docs/testing.md)")
      ->check(CLI::Range(100, 1000000))
      ->capture_default_str();
  cmd->add_option("--frame-spacing-us", o->frame_spacing_us, "Time between the frames of one cycle [us]")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  cmd->add_flag("--motor-only", o->motor_only, "Keep only the motor frames (drop sensor and other frames)");
  cmd->add_option("--start-s", o->start_s,
                  "Timestamp of the first cycle [s since the epoch]; default: as input")
      ->check(CLI::Range(0.0, static_cast<double>(kMaxReplayTimeUs) * 1e-6));
  cmd->callback([o] { runOrExit("retime", [&] { return runRetime(*o); }); });
}

}  // namespace gripforce::cli
