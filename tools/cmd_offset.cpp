// SPDX-License-Identifier: MIT
// gripforce offset: the free-motion drive-torque offset of a session (estimators/session_offset.hpp) from
// candump logs, no force sensor needed. Without --reference it writes the [session_offset] reference of the
// training session for gripforced's start-up calibration; with --reference it writes the fixed offset of
// this session against that one (docs/estimators.md "Session offset").
#include <cmath>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "daemon/daemon_config.hpp"
#include "drivers/output_file.hpp"
#include "estimators/session_offset.hpp"
#include "gripforce/version.hpp"
#include "tools/cli.hpp"
#include "tools/gp_dataset.hpp"  // kMaxCyclePeriodMismatch
#include "tools/log_cycles.hpp"

namespace gripforce::cli {
namespace {

struct OffsetCliOptions {
  std::vector<std::string> logs;
  std::vector<std::string> reference;
  std::string output;
  std::string config;
  double window_s = -1.0;  ///< < 0: [session_offset] window_s
  bool whole_log = false;
};

constexpr const char* kJawName[est::kJaws] = {"left", "right"};

/// Pooled fit per jaw over the first window_s (or every cycle) of each log, as the daemon's window runs.
std::array<est::FreeMotionFit::Result, est::kJaws> fitLogs(const std::vector<std::string>& paths,
                                                           const daemon::DaemonConfig& config,
                                                           double window_s, bool whole_log) {
  const est::SessionOffsetConfig& so = config.session_offset;
  const double period_s = static_cast<double>(config.loop.control_period_us) * 1e-6;
  std::array<est::FreeMotionFit, est::kJaws> pooled{est::FreeMotionFit(so), est::FreeMotionFit(so)};
  for (const std::string& path : paths) {
    const Recording rec = loadRecording(path, config.protocol);  // throws naming the file
    if (rec.completeCycles() < 2) throw std::runtime_error(path + ": fewer than 2 complete motor cycles");
    // The velocity filter steps by [loop] control_period_us, as in the daemon: the log must run at it.
    const double log_period_s = rec.medianCyclePeriod_s();
    if (std::abs(log_period_s - period_s) > kMaxCyclePeriodMismatch * period_s)
      throw std::runtime_error(path + ": its median cycle period is " + std::to_string(log_period_s * 1e3) +
                               " ms but [loop] control_period_us is " +
                               std::to_string(config.loop.control_period_us) +
                               ": give a -c whose control_period_us is the log's");
    std::array<est::FreeMotionFit, est::kJaws> fit{est::FreeMotionFit(so), est::FreeMotionFit(so)};
    std::array<est::VelocityFilter, est::kJaws> velocity{
        est::VelocityFilter(est::freeMotionVelocityConfig(period_s)),
        est::VelocityFilter(est::freeMotionVelocityConfig(period_s))};
    std::int64_t first_us = -1, previous_us = -1;
    for (const RecordedCycle& c : rec.cycles) {
      if (first_us < 0) first_us = c.time_us;
      if (!whole_log && static_cast<double>(c.time_us - first_us) * 1e-6 >= window_s) break;
      if (!c.usable()) continue;  // the filter bridges the gap at the next usable cycle (stepsIn(dt_s))
      const double dt_s = previous_us < 0 ? period_s : static_cast<double>(c.time_us - previous_us) * 1e-6;
      previous_us = c.time_us;
      const est::CycleInput in = c.input(dt_s);
      for (std::size_t j = 0; j < est::kJaws; ++j) {
        const std::size_t m = config.protocol.instrument.jaw_motor[j];
        // The daemon's rule: a jaw whose drive is not ready adds nothing (drv::jawInputsReady).
        if (drv::jawInputsReady(c.status, config.protocol.instrument, j))
          est::addFreeMotionCycle(velocity[j], fit[j], in.position_rad[m], in.torque_nm[m], dt_s);
        else
          velocity[j].predictOnly(velocity[j].stepsIn(dt_s));
      }
    }
    for (std::size_t j = 0; j < est::kJaws; ++j) pooled[j].merge(fit[j]);
  }
  return {pooled[0].solve(), pooled[1].solve()};
}

std::string resultLine(const est::FreeMotionFit::Result& r) {
  char buf[320];
  if (r.status == est::FreeMotionFitStatus::kPoorFit) {
    std::snprintf(buf, sizeof buf,
                  "no offset: %s: residual RMS %.5f N m (c would be %+.6f N m; %lld forward, %lld backward "
                  "moving cycles)",
                  est::toString(r.status), r.residual_rms_nm, r.offset_nm,
                  static_cast<long long>(r.forward_cycles), static_cast<long long>(r.backward_cycles));
  } else if (r.status != est::FreeMotionFitStatus::kOk) {
    std::snprintf(buf, sizeof buf, "no offset: %s (%lld forward, %lld backward moving cycles)",
                  est::toString(r.status), static_cast<long long>(r.forward_cycles),
                  static_cast<long long>(r.backward_cycles));
  } else {
    std::snprintf(buf, sizeof buf,
                  "c %+.6f +- %.6f N m, Coulomb %+.5f N m, viscous %+.5f N m s/rad, residual RMS %.5f N m "
                  "(%lld forward, %lld backward moving cycles)",
                  r.offset_nm, r.offset_se_nm, r.coulomb_nm, r.viscous_nm_s, r.residual_rms_nm,
                  static_cast<long long>(r.forward_cycles), static_cast<long long>(r.backward_cycles));
  }
  return buf;
}

int runOffset(const OffsetCliOptions& o) {
  std::FILE* const report = drv::isStdoutPath(o.output) ? stderr : stdout;
  std::vector<std::string> inputs = o.logs;
  inputs.insert(inputs.end(), o.reference.begin(), o.reference.end());
  if (!o.config.empty()) inputs.push_back(o.config);
  if (const std::string problem = drv::outputProblem(o.output, inputs); !problem.empty()) {
    std::fprintf(stderr, "offset: %s\n", problem.c_str());
    return kExitBadInput;
  }
  daemon::DaemonConfig config;
  if (!o.config.empty()) config = daemon::loadDaemonConfig(o.config);
  const double window_s = o.window_s > 0.0 ? o.window_s : config.session_offset.window_s;
  const char* span = o.whole_log ? "every cycle" : "the first window";

  const auto session = fitLogs(o.logs, config, window_s, o.whole_log);
  std::fprintf(report,
               "offset: %zu logs, %s (window_s %g), free-motion fit tau = c + f_c tanh(v/%g) + b v, "
               "|v| >= %g rad/s:\n",
               o.logs.size(), span, window_s, config.session_offset.coulomb_speed_rad_s,
               config.session_offset.min_speed_rad_s);
  for (std::size_t j = 0; j < est::kJaws; ++j)
    std::fprintf(report, "  %-5s %s\n", kJawName[j], resultLine(session[j]).c_str());

  std::array<est::FreeMotionFit::Result, est::kJaws> reference{};
  const bool fixed = !o.reference.empty();
  if (fixed) {
    reference = fitLogs(o.reference, config, window_s, o.whole_log);
    std::fprintf(report, "reference: %zu logs, %s:\n", o.reference.size(), span);
    for (std::size_t j = 0; j < est::kJaws; ++j)
      std::fprintf(report, "  %-5s %s\n", kJawName[j], resultLine(reference[j]).c_str());
  }

  est::SessionOffsetConfig out = config.session_offset;
  out.mode = fixed ? est::SessionOffsetMode::kFixed : est::SessionOffsetMode::kStartup;
  if (!o.whole_log) out.window_s = window_s;
  std::string comments;
  int fitted = 0;
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    const bool ok = session[j].status == est::FreeMotionFitStatus::kOk &&
                    (!fixed || reference[j].status == est::FreeMotionFitStatus::kOk);
    char line[200];
    if (!ok) {
      std::snprintf(line, sizeof line, "# %s jaw: no fit (see above): its value is 0%s\n", kJawName[j],
                    fixed ? ", no correction" : "");
      std::fprintf(stderr, "offset: warning: %s", line + 2);
      comments += line;
      continue;
    }
    ++fitted;
    if (fixed) {
      const double delta = session[j].offset_nm - reference[j].offset_nm;
      const double se = std::hypot(session[j].offset_se_nm, reference[j].offset_se_nm);
      out.torque_offset_nm[j] = delta;
      std::snprintf(line, sizeof line,
                    "# %s jaw: offset %+.6f +- %.6f N m (this session's c minus the reference's)\n",
                    kJawName[j], delta, se);
    } else {
      out.reference_offset_nm[j] = session[j].offset_nm;
      std::snprintf(line, sizeof line, "# %s jaw: reference c %+.6f +- %.6f N m\n", kJawName[j],
                    session[j].offset_nm, session[j].offset_se_nm);
    }
    std::fprintf(report, "%s", line + 2);
    comments += line;
  }
  if (fitted == 0) {
    std::fprintf(
        stderr,
        "offset: no jaw could be fitted (why: above): the logs need the jaw free and moving both ways "
        "(|v| >= min_speed_rad_s, at least min_cycles_per_direction cycles each, residual RMS <= "
        "max_residual_rms_nm)%s\n",
        o.whole_log ? "" : "; --whole-log uses more than the first window");
    return kExitBadInput;
  }
  // A start-up reference of 0 for a jaw that could not be fitted would let gripforced subtract that jaw's
  // whole c and call it calibrated: refuse, rather than write a reference that looks real.
  if (!fixed && fitted < static_cast<int>(est::kJaws)) {
    std::fprintf(stderr,
                 "offset: a start-up reference needs both jaws fitted (see above); for a bench with one jaw, "
                 "use --reference to write a fixed offset\n");
    return kExitBadInput;
  }
  if (const std::string why = est::validateSessionOffsetConfig(out); !why.empty()) {
    std::fprintf(stderr, "offset: the result is not a usable [session_offset]: %s\n", why.c_str());
    return kExitBadInput;
  }

  std::string text =
      std::string("# [session_offset] by gripforce offset ") + kBuildId + ", " + utcTimestamp() +
      "\n# method: docs/estimators.md \"Session offset\"; for gripforced, replace the\n"
      "# [session_offset] table of gripforced.toml by this one; gripforce eval -c reads it too.\n"
      "# logs (" +
      span + "):";
  for (const std::string& l : o.logs) text += " " + l;
  if (fixed) {
    text += "\n# reference logs:";
    for (const std::string& l : o.reference) text += " " + l;
  }
  text += "\n" + comments + daemon::sessionOffsetToml(out);
  if (!writeTextOutput("offset", o.output, text)) return kExitBadInput;
  std::fprintf(report, "offset: wrote %s (mode = \"%s\")\n", o.output.c_str(), est::toString(out.mode));
  return 0;
}

}  // namespace

void addOffsetCommand(CLI::App& app) {
  auto o = std::make_shared<OffsetCliOptions>();
  auto* cmd = app.add_subcommand(
      "offset",
      "Fit the free-motion drive-torque offset of a session from candump logs (no force sensor needed) and "
      "write the [session_offset] table: the start-up reference of a training session, or with --reference "
      "the fixed offset of these logs' session against it (docs/estimators.md \"Session offset\")");
  cmd->add_option("logs", o->logs, "candump -l logs of the session, jaw free (open, moving both ways)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--reference", o->reference,
                  "Logs of the training session under the same routine: write mode = \"fixed\" with this "
                  "session's offset against them (without it: mode = \"startup\" with these logs as the "
                  "reference)")
      ->check(CLI::ExistingFile);
  cmd->add_option("-o,--output", o->output,
                  "Output TOML file ('-': standard output); never one of the inputs")
      ->required();
  cmd->add_option(
         "-c,--config", o->config,
         "gripforced.toml: its [protocol] map reads the logs, its [loop] period and [session_offset] "
         "fit settings are used and written back")
      ->check(CLI::ExistingFile);
  cmd->add_option("--window-s", o->window_s,
                  "Fit the first this many seconds of each log [s] (default: [session_offset] window_s)")
      ->check(CLI::Range(0.1, 600.0));
  cmd->add_flag("--whole-log", o->whole_log, "Fit every cycle of each log, not only the first window");
  cmd->callback([o] { runOrExit("offset", [&] { return runOffset(*o); }); });
}

}  // namespace gripforce::cli
