// SPDX-License-Identifier: MIT
// gripforce identify: fit the dynamic-model UKF's jaw parameters to recordings with a force sensor and write
// the [dynamic_ukf] table gripforced and `gripforce eval -c` read (tools/dynamic_identification.hpp has the
// method, docs/estimators.md "Identifying the dynamic model" its justification and measured effect).
#include <cmath>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "daemon/daemon_config.hpp"
#include "drivers/output_file.hpp"
#include "gripforce/version.hpp"
#include "tools/cli.hpp"
#include "tools/dynamic_identification.hpp"
#include "tools/gp_dataset.hpp"  // loadTrainingLogs

namespace gripforce::cli {
namespace {

struct IdentifyCliOptions {
  std::vector<std::string> logs;
  std::string output;
  std::string config;
  std::size_t half_window = IdentifyOptions{}.half_window;
  double coverage_target = 0.99;
  /// Stage 2's force random-walk grid [N/√s], refined by two geometric bisections.
  std::vector<double> force_rw_grid = {0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0};
  bool no_noise = false;
  std::string torque_sign = "auto";
};

constexpr const char* kJawName[est::kJaws] = {"left", "right"};

std::string quantityLine(const FittedQuantity& q) {
  char buf[256];
  std::snprintf(buf, sizeof buf, "%-22s %12.5g +- %-10.3g %-10s (bound >= %g%s)", q.name.c_str(), q.value,
                q.se, q.unit.c_str(), q.lower, q.at_bound ? ", AT THE BOUND: fixed there" : "");
  return buf;
}

int runIdentify(const IdentifyCliOptions& o) {
  // The report goes to standard error when the table itself goes to standard output (-o -).
  std::FILE* const report = drv::isStdoutPath(o.output) ? stderr : stdout;
  std::vector<std::string> inputs = o.logs;
  if (!o.config.empty()) inputs.push_back(o.config);
  if (const std::string problem = drv::outputProblem(o.output, inputs); !problem.empty()) {
    std::fprintf(stderr, "identify: %s\n", problem.c_str());
    return kExitBadInput;
  }
  daemon::DaemonConfig config;  // defaults = config/gripforced.toml's values
  if (!o.config.empty()) config = daemon::loadDaemonConfig(o.config);
  const est::InstrumentMap& instrument = config.protocol.instrument;
  const TrainingLogs logs = loadTrainingLogs(o.logs, config.protocol);  // throws naming the log

  // Which jaws have a force sensor: a measured force that is not 0 throughout.
  std::array<bool, est::kJaws> use{};
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    for (const Recording& rec : logs.recordings)
      for (const RecordedCycle& c : rec.cycles)
        if (c.usable() && c.has_force && std::abs(c.measured_force_n[j]) > 1e-3) use[j] = true;
  }
  if (!use[0] && !use[1]) {
    std::fprintf(stderr,
                 "identify: the measured grip force is 0 in every cycle of every log: identification needs "
                 "recordings with a force sensor while the jaw grips\n");
    return kExitBadInput;
  }
  std::vector<JawSeries> series;
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    if (!use[j]) continue;
    for (const Recording& rec : logs.recordings) {
      std::vector<JawSeries> s = jawSeries(rec, instrument, j);
      series.insert(series.end(), std::make_move_iterator(s.begin()), std::make_move_iterator(s.end()));
    }
  }
  IdentifyOptions io;
  io.half_window = o.half_window;
  io.fit_torque_sign = o.torque_sign == "auto";  // CLI::IsMember allows auto, +1, 1, -1 only
  io.torque_sign = o.torque_sign == "-1" ? -1.0 : 1.0;
  const est::JawModelParams& nominal = config.dynamic_ukf.jaw[0];
  const LinearFitResult fit = fitJawModel(series, nominal, io);

  est::DynamicUkfConfig out_config = config.dynamic_ukf;
  out_config.jaw = {fit.params, fit.params};
  out_config.wrist_motor_coupling = {fit.coupling, fit.coupling};
  out_config.torque_sign = {fit.torque_sign, fit.torque_sign};
  if (const std::string why = est::validateDynamicUkfConfig(out_config); !why.empty()) {
    std::fprintf(stderr, "identify: the fitted parameters are not usable: %s\n", why.c_str());
    return kExitBadInput;
  }
  if (!(fit.params.contact_lever_m >= 1e-4 && fit.params.contact_lever_m <= 0.1)) {
    std::fprintf(
        stderr,
        "identify: fitted contact_lever_m %.4g m is outside [dynamic_ukf]'s [1e-4, 0.1] m: the force "
        "and torque units of the logs do not match a jaw of these radii (motor_radius_m, "
        "link_radius_m in -c CONFIG)\n",
        fit.params.contact_lever_m);
    return kExitBadInput;
  }

  std::fprintf(
      report,
      "identify: %zu logs, jaws used:%s%s, %zu regression rows (%zu moving), Savitzky-Golay window %zu "
      "cycles at %.4f ms\n",
      o.logs.size(), use[0] ? " left" : "", use[1] ? " right" : "", fit.rows, fit.moving_rows,
      2 * o.half_window + 1, logs.period_s * 1e3);
  std::fprintf(report, "stage 1, least squares on the equation of motion (value +- standard error):\n");
  for (const FittedQuantity& q : fit.quantities) std::fprintf(report, "  %s\n", quantityLine(q).c_str());
  if (!fit.coupling_fitted)
    std::fprintf(report, "  wrist_motor_coupling %g rad/rad as given: the wrist does not move in the logs\n",
                 fit.coupling);
  std::fprintf(report, "  torque_sign %+g: %s%s\n", fit.torque_sign,
               fit.torque_sign > 0 ? "positive drive torque turns the motor towards +q_m"
                                   : "the drive reports torque against its position's direction",
               o.torque_sign != "auto" ? " (given)"
               : fit.torque_sign < 0   ? " (the residual is smaller than with +1)"
                                       : "");
  std::fprintf(report, "  residual torque RMS %.4g N m of %.4g N m (R^2 %.4f), condition number %.3g\n",
               fit.residual_rms_nm, fit.torque_rms_nm,
               1.0 - fit.residual_rms_nm * fit.residual_rms_nm / (fit.torque_rms_nm * fit.torque_rms_nm),
               fit.condition);
  std::fprintf(report,
               "  kept as given (not observable without the jaw angle): cable_stiffness_n_m %g, "
               "cable_damping_n_s_m %g, coulomb_speed_rad_s %g, link_inertia_kg_m2 %g, radii %g / %g m\n",
               nominal.cable_stiffness_n_m, nominal.cable_damping_n_s_m, nominal.coulomb_speed_rad_s,
               nominal.link_inertia_kg_m2, nominal.motor_radius_m, nominal.link_radius_m);

  // Stage 2: the force random walk, smallest on the grid with the target coverage on the training logs (if
  // none reaches it, the one with the smallest training mean error, and a warning).
  std::string noise_note = "force_rw_n_per_sqrt_s as given (--no-noise)";
  const std::array<bool, est::kJaws> jaws = use;
  if (!o.no_noise) {
    std::fprintf(
        report,
        "stage 2, force random walk (UKF on the training logs, scored against the measured force):\n");
    bool reached = false;
    UkfScore best{};
    double best_rw = o.force_rw_grid.back();
    const auto score = [&](double rw) {
      est::DynamicUkfConfig c = out_config;
      for (auto& n : c.noise) n.force_rw_n_per_sqrt_s = rw;
      const UkfScore s = scoreDynamicUkf(c, instrument, logs.recordings, jaws);
      std::fprintf(report,
                   "  force_rw %-8.4g N/sqrt(s): mean |e| %.4f N, +-3 sigma coverage %.2f %% (%zu cycles)\n",
                   rw, s.mean_abs_n, 100.0 * s.coverage, s.cycles);
      return s;
    };
    double below = 0.0;  // largest grid value below the target
    UkfScore lowest{};   // the grid value with the smallest training mean error
    double lowest_rw = 0.0;
    for (const double rw : o.force_rw_grid) {
      const UkfScore s = score(rw);
      best = s;
      best_rw = rw;
      if (lowest_rw == 0.0 || s.mean_abs_n < lowest.mean_abs_n) lowest = s, lowest_rw = rw;
      if (s.coverage >= o.coverage_target) {
        reached = true;
        break;
      }
      below = rw;
    }
    // Two bisections (geometric) between the last value below the target and the first above it.
    for (int it = 0; reached && below > 0.0 && it < 2; ++it) {
      const double mid = std::sqrt(below * best_rw);
      const UkfScore s = score(mid);
      if (s.coverage >= o.coverage_target) {
        best = s;
        best_rw = mid;
      } else {
        below = mid;
      }
    }
    // No value reaches the target: more random walk buys coverage with accuracy; keep the most accurate.
    if (!reached) best = lowest, best_rw = lowest_rw;
    for (auto& n : out_config.noise) n.force_rw_n_per_sqrt_s = best_rw;
    char buf[240];
    std::snprintf(buf, sizeof buf, "force_rw_n_per_sqrt_s %g: training mean |e| %.4f N, coverage %.2f %%%s",
                  best_rw, best.mean_abs_n, 100.0 * best.coverage,
                  reached ? "" : " (no grid value reaches the target: the one with the smallest mean error)");
    noise_note = buf;
    if (!reached)
      std::fprintf(
          stderr,
          "identify: warning: +-3 sigma coverage on the training logs stays below %.1f %% on the whole "
          "grid; kept force_rw %g N/sqrt(s), the smallest mean error (coverage %.2f %%)\n",
          100.0 * o.coverage_target, best_rw, 100.0 * best.coverage);
  }

  std::string text =
      std::string("# [dynamic_ukf] identified by gripforce identify ") + kBuildId + ", " + utcTimestamp() +
      "\n# method: docs/estimators.md \"Identifying the dynamic model\"; for gripforced, replace the\n"
      "# [dynamic_ukf] table of gripforced.toml by this one; gripforce eval -c reads this file alone\n"
      "# (every other table at its default).\n# logs:";
  for (const std::string& l : o.logs) text += " " + l;
  text += std::string("\n# jaws used:") + (use[0] ? " left" : "") + (use[1] ? " right" : "") + ", " +
          std::to_string(fit.rows) + " rows\n# fitted (value +- standard error):\n";
  for (const FittedQuantity& q : fit.quantities) text += "#   " + quantityLine(q) + "\n";
  text += "# " + noise_note + "\n";
  text += daemon::dynamicUkfToml(out_config);
  if (!writeTextOutput("identify", o.output, text)) return kExitBadInput;
  std::fprintf(report, "identify: wrote %s\n", o.output.c_str());
  return 0;
}

}  // namespace

void addIdentifyCommand(CLI::App& app) {
  auto o = std::make_shared<IdentifyCliOptions>();
  auto* cmd = app.add_subcommand(
      "identify",
      "Fit the dynamic-model UKF's jaw parameters (inertia, Coulomb and viscous friction, contact lever and "
      "direction, wrist coupling, force random walk) to candump logs with a force sensor and write the "
      "[dynamic_ukf] table for gripforced.toml and 'gripforce eval -c' (docs/estimators.md)");
  cmd->add_option("logs", o->logs, "Training candump -l logs with force-sensor frames")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("-o,--output", o->output,
                  "Output TOML file ('-': standard output); never one of the inputs")
      ->required();
  cmd->add_option("-c,--config", o->config,
                  "gripforced.toml: its [protocol] map reads the logs and its [dynamic_ukf] values are the "
                  "starting point (radii, cable k_e/b_e, bounding filter are kept)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--half-window", o->half_window,
                  "Savitzky-Golay half window h [cycles]: derivatives from a quadratic fit over 2h+1 cycles")
      ->check(CLI::Range(2, 500))
      ->capture_default_str();
  cmd->add_option("--coverage", o->coverage_target,
                  "Target +-3 sigma coverage of the measured force on the training logs (stage 2) [-]")
      ->check(CLI::Range(0.5, 0.9999))
      ->capture_default_str();
  cmd->add_flag("--no-noise", o->no_noise, "Skip stage 2: keep force_rw_n_per_sqrt_s as given");
  cmd->add_option(
         "--torque-sign", o->torque_sign,
         "The drive's torque sign (torque_sign): auto = the one with the smaller residual, or +1 / -1")
      ->check(CLI::IsMember({"auto", "+1", "1", "-1"}))
      ->capture_default_str();
  cmd->callback([o] { runOrExit("identify", [&] { return runIdentify(*o); }); });
}

}  // namespace gripforce::cli
