// SPDX-License-Identifier: MIT
// gripforce train: a GP2/GP3 model from a candump log with motor and force-sensor frames.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <stdexcept>
#include <string>

#include "estimators/gp_model_format.hpp"
#include "estimators/gp_predictor.hpp"
#include "estimators/gp_train.hpp"
#include "tools/cli.hpp"
#include "tools/gp_dataset.hpp"
#include "tools/model_file.hpp"
#include "tools/recording.hpp"
#include "tools/version.hpp"

namespace gripforce::cli {
namespace {

struct TrainOptions {
  std::string log;
  std::string output;
  std::string estimator = "gp2";
  std::string hyper = "optimize";
  std::size_t max_points = 500;
  std::size_t decimate = 0;      // 0: to the seed's 10 Hz
  std::string coupling = "fit";  // docs/gp.md: compensation beat the wrist input in every simulated case
  bool wrist_input = false;
  int restarts = 5;
  std::uint64_t seed = 1;
  double range_margin = 0.1;
  double ood_sigma_fraction = 0.5;
  std::string instrument = "unnamed";
  bool quiet = false;
};

int runTrain(const TrainOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  est::GpFeatureConfig features;
  if (o.estimator == "gp2") {
    features.kind = est::EstimatorKind::kGp2;
  } else if (o.estimator == "gp3") {
    features.kind = est::EstimatorKind::kGp3;
  } else {
    std::fprintf(stderr, "train: --estimator must be gp2 or gp3, not '%s'\n", o.estimator.c_str());
    return kExitBadInput;
  }
  features.wrist_input = o.wrist_input;

  Recording rec;
  try {
    rec = loadRecording(o.log);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "train: %s\n", e.what());
    return kExitBadInput;
  }
  const double period_s = rec.medianCyclePeriod_s();
  if (rec.cyclesWithForce() < 2 || !(period_s > 0.0)) {
    std::fprintf(
        stderr,
        "train: %s: %zu complete cycles with a force-sensor frame (0x300 paired by sequence number); "
        "training needs at least 2\n",
        o.log.c_str(), rec.cyclesWithForce());
    return kExitBadInput;
  }
  features.velocity.sample_period_s = period_s;  // GP3's filter runs at the recording's cycle rate

  if (o.coupling == "none") {
    features.coupling_compensation = false;
  } else if (o.coupling == "fit") {
    features.coupling_compensation = true;
    features.coupling_rad_rad = fitCouplingFromRecording(rec, features);
  } else {
    std::size_t used = 0;
    double c = 0.0;
    try {
      c = std::stod(o.coupling, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != o.coupling.size() || !std::isfinite(c)) {
      std::fprintf(stderr, "train: --coupling must be none, fit or a number [rad/rad], not '%s'\n",
                   o.coupling.c_str());
      return kExitBadInput;
    }
    features.coupling_compensation = true;
    features.coupling_rad_rad = {c, c};
  }

  std::size_t decimate = o.decimate;
  if (decimate == 0)
    decimate = std::max<std::size_t>(1, static_cast<std::size_t>(std::lround(0.1 / period_s)));
  const GpDataset ds = buildGpDataset(rec, features, decimate);
  std::printf(
      "train: %s: %zu frames, %zu complete cycles (%zu incomplete), %zu with measured force, "
      "%.3f ms cycle, %llu frames lost by the capture, %llu rejected, %llu orphan sensor frames\n",
      o.log.c_str(), static_cast<std::size_t>(rec.frames), rec.completeCycles(),
      rec.cycles.size() - rec.completeCycles(), ds.labelled, period_s * 1e3,
      static_cast<unsigned long long>(rec.dropped_frames),
      static_cast<unsigned long long>(rec.rejected_frames),
      static_cast<unsigned long long>(rec.orphan_sensor_frames));
  if (ds.size() < 2) {
    std::fprintf(stderr, "train: only %zu samples after decimation by %zu\n", ds.size(), decimate);
    return kExitBadInput;
  }

  est::GpTrainConfig tc;
  tc.optimize = o.hyper == "optimize";
  tc.initial = est::paperHyper(features.dims());
  tc.restarts = o.restarts;
  tc.seed = o.seed;
  tc.range_margin = o.range_margin;
  tc.ood_latent_sd_fraction = o.ood_sigma_fraction;

  est::GpModel model;
  model.features = features;
  const char* jaw_name[] = {"left", "right"};
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    std::vector<double> x = ds.inputs[j], y = ds.targets[j];
    if (std::all_of(y.begin(), y.end(), [&](double v) { return v == y.front(); }))
      std::fprintf(stderr,
                   "train: warning: %s jaw: every measured force is %g N (no sensor on this jaw?); its model "
                   "predicts that constant\n",
                   jaw_name[j], y.front());
    if (y.size() > o.max_points) {
      const auto norm = est::computeStandardisation(x, y, ds.dims);
      const auto idx = est::selectSubset(x, ds.dims, norm, o.max_points);
      std::vector<double> xs, ys;
      for (std::size_t i : idx) {
        for (std::size_t k = 0; k < ds.dims; ++k) xs.push_back(x[i * ds.dims + k]);
        ys.push_back(y[i]);
      }
      x.swap(xs);
      y.swap(ys);
    }
    est::GpProgressFn progress;
    if (!o.quiet)
      progress = [&](const est::GpTrainProgress& p) {
        std::fprintf(stderr,
                     "\rtrain: %-5s jaw  start %d/%d  evaluation %3d  log-likelihood %12.4f  best %12.4f",
                     jaw_name[j], p.start + 1, o.restarts + 1, p.evaluations, p.lml, p.best_lml);
      };
    try {
      model.jaws[j] = est::trainJaw(x, y, ds.dims, tc, progress);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "\ntrain: %s jaw: %s\n", jaw_name[j], e.what());
      return kExitBadInput;
    }
    if (!o.quiet && tc.optimize) std::fprintf(stderr, "\n");
  }

  model.provenance.created_unix_s = static_cast<std::int64_t>(std::time(nullptr));
  model.provenance.tool_version = kVersion;
  model.provenance.instrument = o.instrument;
  const std::size_t slash = o.log.find_last_of('/');
  model.provenance.source_name = slash == std::string::npos ? o.log : o.log.substr(slash + 1);
  try {
    model.provenance.source_sha256 = sha256File(o.log);
    writeModelFile(o.output, model);
    (void)readModelFile(o.output);  // the file we wrote must load: it is what the daemon will read
  } catch (const std::exception& e) {
    std::fprintf(stderr, "train: %s\n", e.what());
    return 1;
  }

  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("train: %s, %zu inputs (%s%s%s), decimation %zu, hyperparameters %s\n", o.estimator.c_str(),
              ds.dims, features.kind == est::EstimatorKind::kGp3 ? "q_m, tau, qdot_m" : "q_m, tau",
              features.wrist_input ? ", q_wrist" : "",
              features.coupling_compensation ? "; q_m - c*q_wrist" : "", decimate, o.hyper.c_str());
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    const est::GpJawModel& m = model.jaws[j];
    std::printf("  %-5s N=%zu  l=(", jaw_name[j], m.size());
    for (std::size_t k = 0; k < m.dims; ++k) std::printf(k ? ", %.4g" : "%.4g", m.hyper.length_scale[k]);
    std::printf(")  sigma_f=%.4g  sigma_n=%.4g  log_marginal_likelihood=%.4f  training_rmse=%.4f N",
                m.hyper.signal_sd, m.hyper.noise_sd, m.log_marginal_likelihood, m.train_rmse_n);
    if (features.coupling_compensation) std::printf("  c=%.5g rad/rad", features.coupling_rad_rad[j]);
    std::printf("\n");
  }
  std::printf("train: wrote %s in %.2f s\n", o.output.c_str(), secs);
  return 0;
}

}  // namespace

void addTrainCommand(CLI::App& app) {
  auto opts = std::make_shared<TrainOptions>();
  auto* cmd =
      app.add_subcommand("train", "Train a GP2/GP3 grip force model from a candump log and freeze it");
  cmd->add_option("log", opts->log,
                  "candump -l log with motor frames (0x110..0x113) and force-sensor frames (0x300)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("-o,--output", opts->output, "model file to write (docs/model-format.md)")->required();
  cmd->add_option("--estimator", opts->estimator, "gp2: inputs (q_m, tau); gp3: (q_m, tau, qdot_m)")
      ->check(CLI::IsMember({"gp2", "gp3"}))
      ->capture_default_str();
  cmd->add_option(
         "--hyper", opts->hyper,
         "paper: l=1.2, sigma_f=0.3, sigma_n=0.6 (standardised); optimize: maximise the log marginal "
         "likelihood (L-BFGS, random restarts)")
      ->check(CLI::IsMember({"paper", "optimize"}))
      ->capture_default_str();
  cmd->add_option("--max-points", opts->max_points,
                  "training points per jaw; longer sets are subset by farthest-point selection")
      ->check(CLI::Range(std::size_t{2}, est::kGpMaxPoints))
      ->capture_default_str();
  cmd->add_option("--decimate", opts->decimate,
                  "keep every K-th labelled cycle (0: to 10 Hz, as the seed paper trained)")
      ->capture_default_str();
  cmd->add_option(
         "--coupling", opts->coupling,
         "cable coupling compensation of the position input q_m - c*q_wrist: none, fit (least squares "
         "per jaw) or c [rad/rad]")
      ->capture_default_str();
  cmd->add_flag("--wrist-input", opts->wrist_input, "add the wrist motor position as one more GP input");
  cmd->add_option("--restarts", opts->restarts, "random restarts of the optimiser")
      ->check(CLI::Range(0, 100))
      ->capture_default_str();
  cmd->add_option("--seed", opts->seed, "seed of the random restarts")->capture_default_str();
  cmd->add_option("--range-margin", opts->range_margin,
                  "out-of-distribution margin beyond the training range, fraction of the range")
      ->check(CLI::Range(0.0, 10.0))
      ->capture_default_str();
  cmd->add_option("--ood-sigma-fraction", opts->ood_sigma_fraction,
                  "out-of-distribution if the latent sigma exceeds this fraction of the prior sigma")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  cmd->add_option("--instrument", opts->instrument, "instrument name stored in the model")
      ->capture_default_str();
  cmd->add_flag("-q,--quiet", opts->quiet, "no progress line");
  cmd->callback([opts] {
    const int rc = runTrain(*opts);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace gripforce::cli
