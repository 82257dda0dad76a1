// SPDX-License-Identifier: MIT
// gripforce train: a GP2/GP3 model from one or more candump logs with motor and force-sensor frames.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <ctime>
#include <stdexcept>
#include <string>
#include <vector>

#include "estimators/gp_model_format.hpp"
#include "estimators/gp_predictor.hpp"
#include "estimators/gp_train.hpp"
#include "gripforce/version.hpp"
#include "tools/cli.hpp"
#include "tools/gp_dataset.hpp"
#include "tools/log_cycles.hpp"
#include "tools/model_writer.hpp"
#include "tools/sha256.hpp"

namespace gripforce::cli {
namespace {

struct TrainOptions {
  std::vector<std::string> logs;
  std::string output;
  std::string estimator = "gp2";
  std::string hyper = "cv";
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

std::string baseName(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

std::vector<std::size_t> countPerLog(const std::vector<std::uint32_t>& source, std::size_t logs) {
  std::vector<std::size_t> n(logs, 0);
  for (std::uint32_t s : source) ++n[s];
  return n;
}

/// The model's provenance of its training logs (the format has one digest and one name; docs/real-data.md):
/// one log: its file's SHA-256 and its file name. Several: the SHA-256 of their 32-byte SHA-256 digests
/// concatenated in the order given, and "N logs: a.log, b.log, ..." (names that do not fit the format's
/// limit are counted instead: "... and K more").
void setSourceProvenance(const std::vector<std::string>& logs, const std::vector<Sha256>& digests,
                         est::GpProvenance& p) {
  if (logs.size() == 1) {
    p.source_sha256 = digests.front();
    p.source_name = baseName(logs.front());  // NAME_MAX (255) is below the format's limit
    return;
  }
  std::vector<std::uint8_t> concatenated;
  for (const Sha256& d : digests) concatenated.insert(concatenated.end(), d.begin(), d.end());
  p.source_sha256 = sha256(concatenated.data(), concatenated.size());
  std::string name = std::to_string(logs.size()) + " logs: ";
  for (std::size_t i = 0; i < logs.size(); ++i) {
    const std::string item = (i ? ", " : "") + baseName(logs[i]);
    const std::string rest = (i ? ", ... and " : "... and ") + std::to_string(logs.size() - i) + " more";
    const bool last = i + 1 == logs.size();
    if (name.size() + item.size() + (last ? 0 : rest.size()) > est::kGpMaxSourceNameChars) {
      name += rest;
      break;
    }
    name += item;
  }
  p.source_name = name;
}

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

  TrainingLogs logs;
  std::vector<Sha256> digests;
  try {
    logs = loadTrainingLogs(o.logs);
    for (const std::string& path : o.logs) digests.push_back(sha256File(path));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "train: %s\n", e.what());
    return kExitBadInput;
  }
  // The same recording twice would double its weight in the pool: almost certainly an overlapping glob.
  for (std::size_t i = 1; i < digests.size(); ++i) {
    for (std::size_t k = 0; k < i; ++k) {
      if (digests[i] == digests[k]) {
        std::fprintf(stderr, "train: %s: same content as %s (SHA-256 %s); give each recording once\n",
                     o.logs[i].c_str(), o.logs[k].c_str(), toHex(digests[i]).c_str());
        return kExitBadInput;
      }
    }
  }
  const double period_s = logs.period_s;
  features.velocity.sample_period_s = period_s;  // GP3's filter runs at the recordings' cycle rate

  if (o.coupling == "none") {
    features.coupling_compensation = false;
  } else if (o.coupling == "fit") {
    features.coupling_compensation = true;
    features.coupling_rad_rad = fitCouplingFromRecordings(logs.recordings, features);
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
  // Each log on its own: its own velocity filter and decimation phase, nothing carried across files.
  const GpDataset ds = buildGpDataset(logs.recordings, features, decimate);
  const std::vector<std::size_t> points_per_log = countPerLog(ds.source, o.logs.size());
  for (std::size_t i = 0; i < o.logs.size(); ++i) {
    const Recording& rec = logs.recordings[i];
    std::printf(
        "train: %s: %zu frames, %zu complete cycles (%zu incomplete), %zu with measured force, "
        "%.3f ms cycle, %llu frames lost by the capture, %llu rejected, %llu orphan sensor frames; "
        "%zu samples\n",
        o.logs[i].c_str(), static_cast<std::size_t>(rec.frames), rec.completeCycles(),
        rec.cycles.size() - rec.completeCycles(), rec.cyclesWithForce(), rec.medianCyclePeriod_s() * 1e3,
        static_cast<unsigned long long>(rec.dropped_frames),
        static_cast<unsigned long long>(rec.rejected_frames),
        static_cast<unsigned long long>(rec.orphan_sensor_frames), points_per_log[i]);
  }
  if (o.logs.size() > 1)
    std::printf("train: pooled %zu samples from %zu logs (%zu labelled cycles, decimation %zu per log)\n",
                ds.size(), o.logs.size(), ds.labelled, decimate);
  if (ds.size() < 2) {
    std::fprintf(stderr, "train: only %zu samples after decimation by %zu\n", ds.size(), decimate);
    return kExitBadInput;
  }

  est::GpTrainConfig tc;
  tc.optimize = o.hyper == "optimize";
  tc.cross_validate = o.hyper == "cv";
  tc.initial = est::paperHyper(features.dims());
  tc.restarts = o.restarts;
  tc.seed = o.seed;
  tc.range_margin = o.range_margin;
  tc.ood_latent_sd_fraction = o.ood_sigma_fraction;

  est::GpModel model;
  model.features = features;
  const char* jaw_name[] = {"left", "right"};
  std::array<std::vector<std::size_t>, est::kJaws> selected_per_log;
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    std::vector<double> x = ds.inputs[j], y = ds.targets[j];
    if (std::all_of(y.begin(), y.end(), [&](double v) { return v == y.front(); }))
      std::fprintf(stderr,
                   "train: warning: %s jaw: every measured force is %g N (no sensor on this jaw?); its model "
                   "predicts that constant\n",
                   jaw_name[j], y.front());
    std::vector<std::uint32_t> source = ds.source;
    if (y.size() > o.max_points) {
      const auto norm = est::computeStandardisation(x, y, ds.dims);
      const auto idx = est::selectSubset(x, ds.dims, norm, o.max_points);
      std::vector<double> xs, ys;
      std::vector<std::uint32_t> ss;
      for (std::size_t i : idx) {
        for (std::size_t k = 0; k < ds.dims; ++k) xs.push_back(x[i * ds.dims + k]);
        ys.push_back(y[i]);
        ss.push_back(source[i]);
      }
      x.swap(xs);
      y.swap(ys);
      source.swap(ss);
    }
    if (o.logs.size() > 1) selected_per_log[j] = countPerLog(source, o.logs.size());
    est::GpProgressFn progress;
    if (!o.quiet && tc.cross_validate) {
      progress = [&](const est::GpTrainProgress& p) {
        std::fprintf(stderr, "\rtrain: %-5s jaw  sweep %d  candidates %3d  held-out NLPD per point %9.4f",
                     jaw_name[j], p.start + 1, p.evaluations, -p.best_lml);
      };
    } else if (!o.quiet) {
      progress = [&](const est::GpTrainProgress& p) {
        std::fprintf(stderr,
                     "\rtrain: %-5s jaw  start %d/%d  evaluation %3d  log-likelihood %12.4f  best %12.4f",
                     jaw_name[j], p.start + 1, o.restarts + 1, p.evaluations, p.lml, p.best_lml);
      };
    }
    try {
      model.jaws[j] = est::trainJaw(x, y, ds.dims, tc, progress);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "\ntrain: %s jaw: %s\n", jaw_name[j], e.what());
      return kExitBadInput;
    }
    if (!o.quiet && (tc.optimize || tc.cross_validate)) std::fprintf(stderr, "\n");
  }

  model.provenance.created_unix_s = static_cast<std::int64_t>(std::time(nullptr));
  model.provenance.tool_version = kVersion;
  model.provenance.instrument = o.instrument;
  setSourceProvenance(o.logs, digests, model.provenance);
  try {
    writeModelFile(o.output, model);
    (void)readModelOrThrow(o.output);  // the file we wrote must load: it is what the daemon will read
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
    if (!selected_per_log[j].empty()) {
      std::printf("        training points per log:");
      for (std::size_t i = 0; i < o.logs.size(); ++i)
        std::printf(" %s %zu", baseName(o.logs[i]).c_str(), selected_per_log[j][i]);
      std::printf("\n");
    }
  }
  if (o.logs.size() > 1)
    std::printf("train: source SHA-256 %s = SHA-256 of the %zu logs' SHA-256 digests in the order given\n",
                toHex(model.provenance.source_sha256).c_str(), o.logs.size());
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
  cmd->add_option("-o,--output", opts->output, "model file to write (docs/model-format.md)")->required();
  cmd->add_option("--estimator", opts->estimator, "gp2: inputs (q_m, tau); gp3: (q_m, tau, qdot_m)")
      ->check(CLI::IsMember({"gp2", "gp3"}))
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
