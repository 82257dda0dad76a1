// SPDX-License-Identifier: MIT
// gripforce train: a GP2/GP3 model from one or more candump logs with motor and force-sensor frames. The
// pipeline is trainGpModel, or trainBestGpModel for --estimator auto (tools/train_model.hpp); this file
// parses the arguments and prints.
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <ctime>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "daemon/daemon_config.hpp"
#include "drivers/output_file.hpp"
#include "estimators/gp_features.hpp"
#include "estimators/gp_model.hpp"
#include "gripforce/version.hpp"
#include "tools/cli.hpp"
#include "tools/model_writer.hpp"
#include "tools/train_model.hpp"

namespace gripforce::cli {
namespace {

std::string shortNumber(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

struct TrainOptions {
  std::vector<std::string> logs;
  std::string output;
  std::string config;  ///< gripforced.toml whose [protocol] map the logs were recorded with
  std::string estimator = "gp2";
  std::string hyper = "cv";
  std::size_t max_points = 500;
  std::size_t decimate = 0;      // 0: to the seed's 10 Hz
  std::string coupling = "fit";  // docs/gp.md: compensation beat the wrist input in every simulated case
  bool wrist_input = false;
  bool rest_input = false;  // --rest-input given (set from the option's count)
  std::string rest;         // its value KIND[:RAD]; empty: torque with its default travel
  int restarts = 5;
  std::uint64_t seed = 1;
  double range_margin = 0.1;
  double ood_cv_quantile = 0.99;
  bool no_sigma_calibration = false;
  double sigma_coverage = 0.995;
  std::string instrument = "unnamed";
  bool quiet = false;
};

/// Live output of trainGpModel: report lines to stdout, warnings and the progress line to stderr. The
/// progress line is rewritten in place (\r) and ended before anything else is printed to stderr.
class TrainConsole {
 public:
  explicit TrainConsole(int restarts) : restarts_(restarts) {}

  TrainModelHooks hooks(bool quiet, HyperSearch hyper) {
    TrainModelHooks h;
    h.report = [](const std::string& line) { std::printf("%s\n", line.c_str()); };
    h.warning = [this](const std::string& line) {
      endLine();
      std::fprintf(stderr, "train: warning: %s\n", line.c_str());
    };
    if (quiet) return h;
    if (hyper == HyperSearch::kCrossValidate) {
      h.progress = [this](std::size_t jaw, const est::GpTrainProgress& p) {
        startLine(jaw);
        std::fprintf(stderr, "\rtrain: %-5s jaw  sweep %d  candidates %3d  held-out NLPD per point %9.4f",
                     kJawName[jaw], p.start + 1, p.evaluations, -p.best_lml);
      };
    } else {
      h.progress = [this](std::size_t jaw, const est::GpTrainProgress& p) {
        startLine(jaw);
        std::fprintf(stderr,
                     "\rtrain: %-5s jaw  start %d/%d  evaluation %3d  log-likelihood %12.4f  best %12.4f",
                     kJawName[jaw], p.start + 1, restarts_ + 1, p.evaluations, p.lml, p.best_lml);
      };
    }
    return h;
  }

  /// Ends an open progress line.
  void endLine() {
    if (open_jaw_ >= 0) std::fprintf(stderr, "\n");
    open_jaw_ = -1;
  }

 private:
  static constexpr const char* kJawName[est::kJaws] = {"left", "right"};

  void startLine(std::size_t jaw) {
    if (open_jaw_ >= 0 && static_cast<std::size_t>(open_jaw_) != jaw) endLine();  // one line per jaw
    open_jaw_ = static_cast<int>(jaw);
  }

  int restarts_ = 0;
  int open_jaw_ = -1;  ///< jaw whose progress line is open, -1: none
};

/// The command line's choices as trainGpModel options; false (with a message) on a value CLI11 cannot check.
[[nodiscard]] bool toModelOptions(const TrainOptions& o, TrainModelOptions& to) {
  if (o.estimator == "gp2") {
    to.kind = est::EstimatorKind::kGp2;
  } else if (o.estimator == "gp3") {
    to.kind = est::EstimatorKind::kGp3;
  } else if (o.estimator != "auto") {  // auto: both kinds, by trainBestGpModel
    std::fprintf(stderr, "train: --estimator must be gp2, gp3 or auto, not '%s'\n", o.estimator.c_str());
    return false;
  }
  if (o.coupling == "none") {
    to.coupling = CouplingMode::kNone;
  } else if (o.coupling == "fit") {
    to.coupling = CouplingMode::kFit;
  } else {
    std::size_t used = 0;
    try {
      to.coupling_rad_rad = std::stod(o.coupling, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != o.coupling.size() || !(std::fabs(to.coupling_rad_rad) <= est::kGpMaxCouplingRadRad)) {
      std::fprintf(stderr, "train: --coupling must be none, fit or a number in [-%g, %g] rad/rad, not '%s'\n",
                   est::kGpMaxCouplingRadRad, est::kGpMaxCouplingRadRad, o.coupling.c_str());
      return false;
    }
    to.coupling = CouplingMode::kFixed;
  }
  to.hyper = o.hyper == "paper" ? HyperSearch::kPaper
             : o.hyper == "cv"  ? HyperSearch::kCrossValidate
                                : HyperSearch::kMaximiseLikelihood;  // CLI::IsMember allows only these
  to.wrist_input = o.wrist_input;
  if (o.rest_input) {
    const std::size_t colon = o.rest.find(':');
    const std::string kind = o.rest.empty() ? "torque" : o.rest.substr(0, colon);
    bool ok = est::parseRestInput(kind, to.rest_input);
    if (ok && colon != std::string::npos) {
      const std::string value = o.rest.substr(colon + 1);
      std::size_t used = 0;
      try {
        to.rest_travel_rad = std::stod(value, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      ok = used == value.size() && to.rest_travel_rad > 0.0 && to.rest_travel_rad <= est::kGpMaxRestTravelRad;
    }
    if (!ok) {
      std::fprintf(stderr,
                   "train: --rest-input takes torque or play, optionally with :L_rad in (0, %g], not '%s'\n",
                   est::kGpMaxRestTravelRad, o.rest.c_str());
      return false;
    }
  }
  to.max_points = o.max_points;
  to.decimate = o.decimate;
  to.restarts = o.restarts;
  to.seed = o.seed;
  to.range_margin = o.range_margin;
  to.ood_cv_quantile = o.ood_cv_quantile;
  to.calibrate_sigma = !o.no_sigma_calibration;
  to.sigma_coverage = o.sigma_coverage;
  to.instrument = o.instrument;
  to.tool_version = kBuildId;  // version and git commit: builds can be told apart
  to.created_unix_s = static_cast<std::int64_t>(std::time(nullptr));
  return true;
}

int runTrain(const TrainOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  TrainModelOptions to;
  if (!toModelOptions(o, to)) return kExitBadInput;
  // Everything about the output is checked before minutes of training: a model is binary (no "-"), the
  // target must be replaceable (not a link, device or directory), not one of the inputs, and creatable (the
  // temporary beside it is created now, so a missing directory or a read-only one fails here, exit 2).
  if (drv::isStdoutPath(o.output)) {
    std::fprintf(stderr, "train: -o -: a model is a binary file; give a file name\n");
    return kExitBadInput;
  }
  std::vector<std::string> inputs = o.logs;
  if (!o.config.empty()) inputs.push_back(o.config);
  if (const std::string problem = drv::outputProblem(o.output, inputs); !problem.empty()) {
    std::fprintf(stderr, "train: %s\n", problem.c_str());
    return kExitBadInput;
  }
  drv::ProtocolConfig protocol;
  if (!o.config.empty()) {
    try {
      protocol = daemon::loadDaemonConfig(o.config).protocol;  // the one loader, as gripforced and eval -c
    } catch (const std::exception& e) {
      std::fprintf(stderr, "train: %s\n", e.what());
      return kExitBadInput;
    }
  }
  drv::OutputFile out;
  if (!out.open(o.output)) {
    std::fprintf(stderr, "train: %s\n", out.error().c_str());
    return kExitBadInput;
  }
  TrainConsole console(o.restarts);
  TrainedModel trained;
  try {
    const TrainingInput input = readTrainingInput(o.logs, protocol);
    const TrainModelHooks hooks = console.hooks(o.quiet, to.hyper);
    trained = o.estimator == "auto" ? trainBestGpModel(input, to, hooks) : trainGpModel(input, to, hooks);
  } catch (const std::exception& e) {
    console.endLine();
    std::fprintf(stderr, "train: %s\n", e.what());
    return kExitBadInput;
  }
  console.endLine();
  try {
    writeModelFile(out, trained.model);
    (void)readModelOrThrow(o.output);  // the file we wrote must load: it is what the daemon will read
  } catch (const std::exception& e) {
    std::fprintf(stderr, "train: %s\n", e.what());
    return kExitBadInput;
  }
  for (std::size_t i = trained.dataset_lines; i < trained.report.size(); ++i)
    std::printf("%s\n", trained.report[i].c_str());  // the model's summary, once it is written
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("train: wrote %s in %.2f s\n", o.output.c_str(), secs);
  return 0;
}

}  // namespace

void addTrainCommand(CLI::App& app) {
  auto opts = std::make_shared<TrainOptions>();
  auto* cmd = app.add_subcommand(
      "train",
      "Train a GP2/GP3 grip force model from one or more candump logs and freeze it.\n"
      "Each log is paired, featurised and decimated on its own (GP3's velocity filter restarts per log),\n"
      "the samples of all logs are pooled, then subset to --max-points by farthest-point selection.\n"
      "The model stores one source SHA-256: the log file's, or for several logs the SHA-256 of their\n"
      "SHA-256 digests concatenated in the order given (docs/real-data.md). All logs must have one\n"
      "median cycle period (within 1 %).");
  cmd->add_option("logs", opts->logs,
                  "candump -l logs with motor frames (0x110..0x113) and force-sensor frames (0x300); several "
                  "are pooled. A missing or unusable log is an error naming it (exit code 2)")
      ->required();
  cmd->add_option("-o,--output", opts->output,
                  "model file to write (.gpm, docs/model-format.md); checked and created before the fit")
      ->required();
  cmd->add_option("-c,--config", opts->config,
                  "gripforced.toml whose [protocol] map (IDs, scales, instrument motors) the logs use; "
                  "default: the default protocol (docs/protocol.md)")
      ->check(CLI::ExistingFile);
  cmd->add_option(
         "--estimator", opts->estimator,
         "gp2: inputs (q_m, tau); gp3: (q_m, tau, qdot_m); auto: trains both with the same options, "
         "scores each one's final hyperparameters by blocked CV (5 contiguous folds of the time-ordered "
         "training points, as --hyper cv, whatever --hyper is) as a held-out RMSE [N] per jaw, and "
         "writes gp3 only if its sum over the jaws with a measured force is more than " +
             std::to_string(std::lround(100.0 * kAutoGp3Margin)) +
             " % below gp2's (docs/gp.md); prints both scores and why. Takes the time of both trainings")
      ->check(CLI::IsMember({"gp2", "gp3", "auto"}))
      ->capture_default_str();
  cmd->add_option(
         "--hyper", opts->hyper,
         "paper: l=1.2, sigma_f=0.3, sigma_n=0.6 (standardised); cv: minimise the held-out predictive "
         "density over contiguous blocks of the training points (5 folds, coordinate search from paper; "
         "generalises to new grasps, docs/gp.md); optimize: maximise the log marginal likelihood (L-BFGS, "
         "random restarts; memorises grasps when the points are correlated in time)")
      ->check(CLI::IsMember({"paper", "cv", "optimize"}))
      ->capture_default_str();
  cmd->add_option("--max-points", opts->max_points,
                  "training points per jaw; longer sets are subset by farthest-point selection")
      ->check(CLI::Range(std::size_t{2}, est::kGpMaxPoints))
      ->capture_default_str();
  cmd->add_option("--decimate", opts->decimate,
                  "keep every K-th labelled cycle of each log (0: to 10 Hz, as the seed paper trained)")
      ->capture_default_str();
  cmd->add_option(
         "--coupling", opts->coupling,
         "cable coupling compensation of the position input q_m - c*q_wrist: none, fit (least squares "
         "per jaw) or c [rad/rad]")
      ->capture_default_str();
  cmd->add_flag("--wrist-input", opts->wrist_input, "add the wrist motor position as one more GP input");
  auto* rest =
      cmd->add_option(
             "--rest-input", opts->rest,
             "add a rest input as the last GP input, for a jaw motor stopped inside its friction band, where "
             "(q_m, tau) do not tell the force (docs/gp.md, 'The jaw at rest'). torque[:L]: the motor torque "
             "averaged over the last L rad of motor travel, held while the motor is still (default, L = " +
                 shortNumber(est::kGpDefaultRestTravelTorqueRad) +
                 "); play[:S]: the signed motor travel since the last reversal, saturated at +-S rad (S = " +
                 shortNumber(est::kGpDefaultRestPlayRad) + "); L, S in (0, " +
                 shortNumber(est::kGpMaxRestTravelRad) +
                 "]. Stored in the model. Not with --wrist-input for gp3 (5 inputs, the most is " +
                 std::to_string(est::kGpMaxDims) + "); --estimator auto trains both kinds with it")
          ->expected(0, 1)
          ->type_name("[KIND[:RAD]]");
  cmd->add_option(
         "--restarts", opts->restarts,
         "--hyper optimize: random starts after the first (the first is the paper point): R makes R+1 "
         "L-BFGS runs, like scikit-learn's n_restarts_optimizer=R; they run in parallel, one per CPU core")
      ->check(CLI::Range(0, 100))
      ->capture_default_str();
  cmd->add_option("--seed", opts->seed, "seed of the random restarts")->capture_default_str();
  cmd->add_option("--range-margin", opts->range_margin,
                  "out-of-distribution margin beyond the training range, fraction of the range")
      ->check(CLI::Range(0.0, est::kGpMaxRangeMargin))
      ->capture_default_str();
  cmd->add_option("--ood-quantile", opts->ood_cv_quantile,
                  "out-of-distribution if the latent sigma exceeds this quantile of the latent sigma of "
                  "held-out blocks of the training points (blocked cross-validation); 1: the range box only")
      ->check(CLI::Range(0.5, 1.0))
      ->capture_default_str();
  cmd->add_option("--sigma-coverage", opts->sigma_coverage,
                  "calibrate the sigma of the true force so this share of held-out training points (blocked "
                  "cross-validation) lies within 3 sigma (docs/gp.md, 'Honest sigma')")
      ->check(CLI::Range(0.5, 0.9999))
      ->capture_default_str();
  cmd->add_flag("--no-sigma-calibration", opts->no_sigma_calibration,
                "keep the GP's own sigma of the true force (kappa = 1); the OOD threshold is still set");
  cmd->add_option("--instrument", opts->instrument, "instrument name stored in the model")
      ->capture_default_str();
  cmd->add_flag("-q,--quiet", opts->quiet, "no progress line");
  cmd->callback([opts, rest] {
    opts->rest_input = rest->count() > 0;
    const int rc = runTrain(*opts);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace gripforce::cli
