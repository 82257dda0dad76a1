// SPDX-License-Identifier: MIT
#include "tools/train_model.hpp"

#include "tools/evaluation.hpp"

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <stdexcept>
#include <utility>

#include "estimators/gp_kernel.hpp"
#include "estimators/gp_model_format.hpp"
#include "tools/log_cycles.hpp"

namespace gripforce::cli {
namespace {

const char* const kJawName[est::kJaws] = {"left", "right"};

__attribute__((format(printf, 1, 2))) std::string format(const char* fmt, ...) {
  va_list args;
  va_start(args, fmt);
  va_list again;
  va_copy(again, args);
  const int n = std::vsnprintf(nullptr, 0, fmt, args);
  va_end(args);
  std::string s(n > 0 ? static_cast<std::size_t>(n) : 0, '\0');
  if (n > 0) std::vsnprintf(s.data(), s.size() + 1, fmt, again);
  va_end(again);
  return s;
}

std::string baseName(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

std::vector<std::size_t> countPerLog(const std::vector<std::uint32_t>& source, std::size_t logs) {
  std::vector<std::size_t> n(logs, 0);
  for (std::uint32_t s : source) ++n[s];
  return n;
}

const char* hyperName(HyperSearch h) {
  switch (h) {
    case HyperSearch::kPaper:
      return "paper";
    case HyperSearch::kCrossValidate:
      return "cv";
    case HyperSearch::kMaximiseLikelihood:
      return "optimize";
  }
  return "?";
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

/// Every measured force the same value: no sensor on this jaw (a one-sensor bench), nothing to learn.
bool constantForce(const std::vector<double>& force_n) {
  return std::all_of(force_n.begin(), force_n.end(), [&](double v) { return v == force_n.front(); });
}

const char* kindName(est::EstimatorKind kind) { return kind == est::EstimatorKind::kGp3 ? "gp3" : "gp2"; }

void checkOptions(const TrainingInput& in, const TrainModelOptions& o) {
  if (in.paths.empty()) throw std::invalid_argument("no training log given");
  if (in.logs.recordings.size() != in.paths.size() || in.digests.size() != in.paths.size())
    throw std::invalid_argument("training input needs one recording and one digest per log");
  if (o.kind != est::EstimatorKind::kGp2 && o.kind != est::EstimatorKind::kGp3)
    throw std::invalid_argument("the estimator must be GP2 or GP3");
  if (o.max_points < 2 || o.max_points > est::kGpMaxPoints)
    throw std::invalid_argument("max points must be 2.." + std::to_string(est::kGpMaxPoints));
  if (o.rest_input != est::RestInput::kNone && o.rest_travel_rad != 0.0 &&
      !(o.rest_travel_rad > 0.0 && o.rest_travel_rad <= est::kGpMaxRestTravelRad))
    throw std::invalid_argument(
        format("the rest input's travel must be in (0, %g] rad", est::kGpMaxRestTravelRad));
  if (o.rest_input != est::RestInput::kNone && o.wrist_input && o.kind == est::EstimatorKind::kGp3)
    throw std::invalid_argument(
        format("gp3 with both the wrist input and the rest input needs 5 inputs; a model has "
               "at most %zu (drop one of them, or train gp2)",
               est::kGpMaxDims));
  if (o.coupling == CouplingMode::kFixed && !std::isfinite(o.coupling_rad_rad))
    throw std::invalid_argument("the coupling coefficient must be finite");
  // The same recording twice would double its weight in the pool: almost certainly an overlapping glob.
  for (std::size_t i = 1; i < in.digests.size(); ++i) {
    for (std::size_t k = 0; k < i; ++k) {
      if (in.digests[i] == in.digests[k])
        throw std::invalid_argument(in.paths[i] + ": same content as " + in.paths[k] + " (SHA-256 " +
                                    toHex(in.digests[i]) + "); give each recording once");
    }
  }
}

est::GpFeatureConfig featureConfig(const TrainingInput& in, const TrainModelOptions& o) {
  est::GpFeatureConfig f;
  f.kind = o.kind;
  f.wrist_input = o.wrist_input;
  f.rest_input = o.rest_input;
  f.rest_travel_rad = o.rest_input == est::RestInput::kNone   ? 0.0
                      : o.rest_travel_rad != 0.0              ? o.rest_travel_rad
                      : o.rest_input == est::RestInput::kPlay ? est::kGpDefaultRestPlayRad
                                                              : est::kGpDefaultRestTravelTorqueRad;
  f.velocity.sample_period_s = in.logs.period_s;  // GP3's filter runs at the recordings' cycle rate
  f.instrument = in.protocol.instrument;  // the motors it reads: the daemon checks its map against this
  switch (o.coupling) {
    case CouplingMode::kNone:
      f.coupling_compensation = false;
      break;
    case CouplingMode::kFit:
      f.coupling_compensation = true;
      f.coupling_rad_rad = fitCouplingFromRecordings(in.logs.recordings, f);
      break;
    case CouplingMode::kFixed:
      f.coupling_compensation = true;
      f.coupling_rad_rad = {o.coupling_rad_rad, o.coupling_rad_rad};
      break;
  }
  return f;
}

/// One line per log, and one for the pool of several.
std::vector<std::string> datasetReport(const TrainingInput& in, const GpDataset& ds, std::size_t decimate) {
  const std::size_t logs = in.paths.size();
  const std::vector<std::size_t> points_per_log = countPerLog(ds.source, logs);
  std::vector<std::string> lines;
  for (std::size_t i = 0; i < logs; ++i) {
    const Recording& rec = in.logs.recordings[i];
    lines.push_back(
        format("train: %s: %zu frames, %zu complete cycles (%zu incomplete), %zu with measured force, "
               "%.3f ms cycle, %llu frames lost by the capture, %llu rejected, %llu orphan sensor frames; "
               "%zu samples",
               in.paths[i].c_str(), static_cast<std::size_t>(rec.frames), rec.completeCycles(),
               rec.cycles.size() - rec.completeCycles(), rec.cyclesWithForce(),
               rec.medianCyclePeriod_s() * 1e3, static_cast<unsigned long long>(rec.dropped_frames),
               static_cast<unsigned long long>(rec.rejected_frames),
               static_cast<unsigned long long>(rec.orphan_sensor_frames), points_per_log[i]));
  }
  if (logs > 1)
    lines.push_back(
        format("train: pooled %zu samples from %zu logs (%zu labelled cycles, decimation %zu per log)",
               ds.size(), logs, ds.labelled, decimate));
  return lines;
}

est::GpTrainConfig trainConfig(const TrainModelOptions& o, std::size_t dims) {
  est::GpTrainConfig tc;
  tc.optimize = o.hyper == HyperSearch::kMaximiseLikelihood;
  tc.cross_validate = o.hyper == HyperSearch::kCrossValidate;
  tc.initial = est::paperHyper(dims);
  tc.restarts = o.restarts;
  tc.seed = o.seed;
  tc.range_margin = o.range_margin;
  tc.ood_cv_quantile = o.ood_cv_quantile;
  tc.calibrate_sigma = o.calibrate_sigma;
  tc.sigma_coverage = o.sigma_coverage;
  return tc;
}

/// σ of one jaw's force-sensor noise over the training logs [N]: whiteNoiseSd of each log's full-rate
/// measured force (NaN where a cycle has none), pooled as the RMS weighted by each log's samples.
double sensorNoiseSdN(std::span<const Recording> recs, std::size_t jaw) {
  double sum = 0.0, weight = 0.0;
  std::vector<double> y;
  for (const Recording& rec : recs) {
    y.clear();
    for (const RecordedCycle& c : rec.cycles)
      y.push_back(c.has_force ? c.measured_force_n[jaw] : std::numeric_limits<double>::quiet_NaN());
    const double sd = whiteNoiseSd(y);
    const auto w = static_cast<double>(y.size());
    sum += w * sd * sd;
    weight += w;
  }
  return weight > 0.0 ? std::sqrt(sum / weight) : 0.0;
}

/// One jaw's training points: all of the pool, or its farthest-point subset of max_points.
struct JawSet {
  std::vector<double> inputs;         ///< N×D raw inputs
  std::vector<double> targets;        ///< N measured forces [N]
  std::vector<std::uint32_t> source;  ///< N indices of the log each point came from
};

JawSet jawSet(const GpDataset& ds, std::size_t jaw, std::size_t max_points) {
  const std::vector<double>& x = ds.inputs[jaw];
  const std::vector<double>& y = ds.targets[jaw];
  if (y.size() <= max_points) return {x, y, ds.source};
  const auto norm = est::computeStandardisation(x, y, ds.dims);
  JawSet s;
  for (std::size_t i : est::selectSubset(x, ds.dims, norm, max_points)) {
    for (std::size_t k = 0; k < ds.dims; ++k) s.inputs.push_back(x[i * ds.dims + k]);
    s.targets.push_back(y[i]);
    s.source.push_back(ds.source[i]);
  }
  return s;
}

/// The summary: inputs and settings, one line per jaw (plus its points per log if pooled), the source digest.
std::vector<std::string> modelReport(const TrainingInput& in, const TrainModelOptions& o,
                                     const est::GpModel& model, std::size_t decimate,
                                     const std::array<std::vector<std::size_t>, est::kJaws>& selected_per_log,
                                     const std::array<est::GpCalibration, est::kJaws>& calibration) {
  const est::GpFeatureConfig& f = model.features;
  std::vector<std::string> lines;
  const est::GpInputLayout layout = f.layout();
  std::string inputs;
  for (std::size_t k = 0; k < layout.dims; ++k)
    inputs += format("%s%s", k ? ", " : "", est::inputName(layout.input[k], f.coupling_compensation));
  if (f.rest_input == est::RestInput::kPlay) inputs += format(" (S=%.4g rad)", f.rest_travel_rad);
  if (f.rest_input == est::RestInput::kTravelTorque)
    inputs += format(" (tau over the last L=%.4g rad of travel)", f.rest_travel_rad);
  lines.push_back(format("train: %s, %zu inputs (%s), decimation %zu, hyperparameters %s", kindName(f.kind),
                         f.dims(), inputs.c_str(), decimate, hyperName(o.hyper)));
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    const est::GpJawModel& m = model.jaws[j];
    std::string line = format("  %-5s N=%zu  l=(", kJawName[j], m.size());
    for (std::size_t k = 0; k < m.dims; ++k) line += format(k ? ", %.4g" : "%.4g", m.hyper.length_scale[k]);
    line += format(")  sigma_f=%.4g  sigma_n=%.4g  log_marginal_likelihood=%.4f  training_rmse=%.4f N",
                   m.hyper.signal_sd, m.hyper.noise_sd, m.log_marginal_likelihood, m.train_rmse_n);
    if (f.coupling_compensation) line += format("  c=%.5g rad/rad", f.coupling_rad_rad[j]);
    lines.push_back(std::move(line));
    const est::GpCalibration& cal = calibration[j];
    lines.push_back(
        format("        sigma of the true force: kappa=%.4g (blocked CV within 3 sigma %.1f %% -> %.1f %%, "
               "%zu points), sensor noise %.4g N, OOD above latent sigma %.4g N",
               m.sigma_scale, 100.0 * cal.coverage_before, 100.0 * cal.coverage_after, cal.points,
               m.sensor_noise_sd_n, m.ood_latent_sd_n));
    if (!selected_per_log[j].empty()) {
      line = "        training points per log:";
      for (std::size_t i = 0; i < in.paths.size(); ++i)
        line += format(" %s %zu", baseName(in.paths[i]).c_str(), selected_per_log[j][i]);
      lines.push_back(std::move(line));
    }
  }
  if (in.paths.size() > 1)
    lines.push_back(
        format("train: source SHA-256 %s = SHA-256 of the %zu logs' SHA-256 digests in the order given",
               toHex(model.provenance.source_sha256).c_str(), in.paths.size()));
  return lines;
}

}  // namespace

TrainingInput readTrainingInput(const std::vector<std::string>& paths, const drv::ProtocolConfig& protocol) {
  TrainingInput in;
  in.paths = paths;
  in.protocol = protocol;
  in.logs = loadTrainingLogs(paths, protocol);
  for (const std::string& path : paths) in.digests.push_back(sha256File(path));
  return in;
}

TrainedModel trainGpModel(const TrainingInput& in, const TrainModelOptions& o, const TrainModelHooks& hooks) {
  checkOptions(in, o);
  TrainedModel out;
  est::GpModel& model = out.model;
  model.features = featureConfig(in, o);
  out.decimate = o.decimate != 0 ? o.decimate
                                 : std::max<std::size_t>(
                                       1, static_cast<std::size_t>(std::lround(0.1 / in.logs.period_s)));
  // Each log on its own: its own velocity filter and decimation phase, nothing carried across files.
  const GpDataset ds = buildGpDataset(in.logs.recordings, model.features, out.decimate);
  for (std::string& line : datasetReport(in, ds, out.decimate)) {
    if (hooks.report) hooks.report(line);  // before the search, which can take a while
    out.report.push_back(std::move(line));
  }
  out.dataset_lines = out.report.size();
  if (ds.size() < 2)
    throw std::invalid_argument(format(
        "only %zu samples after decimation by %zu%s", ds.size(), out.decimate,
        model.features.rest_input == est::RestInput::kNone
            ? ""
            : format(" (the rest input leaves out each log's cycles before a jaw motor has travelled %g rad)",
                     model.features.rest_travel_rad)
                  .c_str()));

  est::GpTrainConfig tc = trainConfig(o, ds.dims);
  std::array<std::vector<std::size_t>, est::kJaws> selected_per_log;
  std::array<est::GpCalibration, est::kJaws> calibration{};
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    const std::vector<double>& all_y = ds.targets[j];
    if (constantForce(all_y)) {
      std::string w = format(
          "%s jaw: every measured force is %g N (no sensor on this jaw?); its model predicts "
          "that constant",
          kJawName[j], all_y.front());
      if (hooks.warning) hooks.warning(w);
      out.warnings.push_back(std::move(w));
    }
    const JawSet s = jawSet(ds, j, o.max_points);
    if (in.paths.size() > 1) selected_per_log[j] = countPerLog(s.source, in.paths.size());
    est::GpProgressFn progress;
    if (hooks.progress) progress = [&](const est::GpTrainProgress& p) { hooks.progress(j, p); };
    try {
      tc.sensor_noise_sd_n = sensorNoiseSdN(in.logs.recordings, j);
      model.jaws[j] = est::trainJaw(s.inputs, s.targets, ds.dims, tc, progress, &calibration[j]);
    } catch (const std::exception& e) {
      throw std::invalid_argument(std::string(kJawName[j]) + " jaw: " + e.what());
    }
  }

  model.provenance.created_unix_s = o.created_unix_s;
  model.provenance.tool_version = o.tool_version;
  model.provenance.instrument = o.instrument;
  setSourceProvenance(in.paths, in.digests, model.provenance);
  for (std::string& line : modelReport(in, o, model, out.decimate, selected_per_log, calibration))
    out.report.push_back(std::move(line));
  return out;
}

EstimatorScore scoreByBlockedCv(const est::GpModel& model, std::size_t folds) {
  EstimatorScore s;
  s.kind = model.features.kind;
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    s.cv_rmse_n[j] = est::blockedCvRmseN(model.jaws[j], folds);
    s.votes[j] = !constantForce(model.jaws[j].targets);
  }
  return s;
}

EstimatorChoice chooseEstimator(const EstimatorScore& gp2, const EstimatorScore& gp3) {
  EstimatorChoice c;
  std::size_t voters = 0;
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    if (!gp2.votes[j] || !gp3.votes[j]) continue;
    c.gp2_n += gp2.cv_rmse_n[j];
    c.gp3_n += gp3.cv_rmse_n[j];
    ++voters;
  }
  const double margin_pct = 100.0 * kAutoGp3Margin;
  if (voters == 0) {
    c.reason = "train: auto: chose gp2: no jaw has a measured force to compare the candidates by";
    return c;
  }
  const char* over = voters == est::kJaws ? "both jaws" : "the one jaw with a measured force";
  // A non-finite GP3 sum fails the comparison: GP3 is never chosen on a failed score.
  if (c.gp3_n < (1.0 - kAutoGp3Margin) * c.gp2_n) {
    c.kind = est::EstimatorKind::kGp3;
    c.reason = format(
        "train: auto: chose gp3: blocked-CV RMSE over %s %.4f N against gp2's %.4f N, %.1f %% lower (more "
        "than "
        "the %.0f %% margin gp3 must beat)",
        over, c.gp3_n, c.gp2_n, 100.0 * (1.0 - c.gp3_n / c.gp2_n), margin_pct);
  } else if (c.gp3_n < c.gp2_n) {
    c.reason = format(
        "train: auto: chose gp2: gp3's blocked-CV RMSE over %s %.4f N is only %.1f %% below gp2's %.4f N, "
        "within the %.0f %% margin that goes to gp2 (fewer inputs)",
        over, c.gp3_n, 100.0 * (1.0 - c.gp3_n / c.gp2_n), c.gp2_n, margin_pct);
  } else {
    c.reason =
        format("train: auto: chose gp2: blocked-CV RMSE over %s %.4f N against gp3's %.4f N, %.1f %% lower",
               over, c.gp2_n, c.gp3_n, 100.0 * (1.0 - c.gp2_n / c.gp3_n));
  }
  return c;
}

TrainedModel trainBestGpModel(const TrainingInput& in, const TrainModelOptions& o,
                              const TrainModelHooks& hooks) {
  constexpr std::array<est::EstimatorKind, 2> kKinds = {est::EstimatorKind::kGp2, est::EstimatorKind::kGp3};
  std::array<TrainedModel, 2> trained;
  std::array<EstimatorScore, 2> scores;
  std::vector<std::string> lines;  // per candidate and jaw, before the chosen one is moved out
  for (std::size_t i = 0; i < kKinds.size(); ++i) {
    TrainModelOptions candidate = o;
    candidate.kind = kKinds[i];
    TrainModelHooks h = hooks;
    if (i > 0) {  // the training set and its warnings are the same for both: said once
      h.report = {};
      h.warning = {};
    }
    trained[i] = trainGpModel(in, candidate, h);
    const est::GpModel& m = trained[i].model;
    // The folds of --hyper cv, whatever search chose the hyperparameters.
    const std::size_t folds = trainConfig(candidate, m.features.dims()).cv_folds;
    scores[i] = scoreByBlockedCv(m, folds);
    for (std::size_t j = 0; j < est::kJaws; ++j)
      lines.push_back(
          format("train: auto: %s %-5s jaw  blocked-CV RMSE %.4f N  (%zu contiguous folds of %zu "
                 "points)%s",
                 kindName(scores[i].kind), kJawName[j], scores[i].cv_rmse_n[j], folds, m.jaws[j].size(),
                 scores[i].votes[j] ? "" : ", no measured force: does not vote"));
  }
  const EstimatorChoice choice = chooseEstimator(scores[0], scores[1]);
  TrainedModel out = std::move(trained[choice.kind == est::EstimatorKind::kGp3 ? 1 : 0]);
  for (std::string& l : lines) out.report.push_back(std::move(l));
  out.report.push_back(choice.reason);
  return out;
}

}  // namespace gripforce::cli
