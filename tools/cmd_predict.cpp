// SPDX-License-Identifier: MIT
// gripforce predict: CSV of raw GP inputs on stdin, mean and sigma of both jaws on stdout.
#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#include "estimators/gp_estimator.hpp"
#include "estimators/gp_predictor.hpp"
#include "tools/cli.hpp"
#include "tools/model_file.hpp"
#include "tools/recording.hpp"

namespace gripforce::cli {
namespace {

struct PredictOptions {
  std::string model;
  bool float32 = false;
  bool flags = false;
  bool header = false;
  std::string log;
  bool summary = false;
};

/// --log: the run-time estimator over a recording's complete cycles (incomplete ones skipped, as the daemon
/// does), against the measured force.
int runPredictLog(const PredictOptions& o, const est::GpModel& model) {
  Recording rec;
  try {
    rec = loadRecording(o.log);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "predict: %s\n", e.what());
    return kExitBadInput;
  }
  est::GpEstimator estimator;
  std::string err;
  if (!estimator.load(model, o.float32 ? est::GpVarianceMode::kFloat32 : est::GpVarianceMode::kExact, err)) {
    std::fprintf(stderr, "predict: %s: %s\n", o.model.c_str(), err.c_str());
    return kExitBadInput;
  }
  std::array<std::vector<double>, est::kJaws> abs_err;
  std::array<std::size_t, est::kJaws> ood{}, within2{};
  if (!o.summary)
    std::printf(
        "time_s,sequence,measured_left_n,mean_left_n,sigma_left_n,flags_left,measured_right_n,mean_right_n,"
        "sigma_right_n,flags_right\n");
  std::int64_t last_us = -1;
  const std::int64_t t0 = rec.cycles.empty() ? 0 : rec.cycles.front().time_us;
  est::CycleOutput out{};
  for (const RecordedCycle& c : rec.cycles) {
    const double dt_s = last_us < 0 ? model.features.velocity.sample_period_s : (c.time_us - last_us) * 1e-6;
    if (!c.complete()) {
      estimator.skip(dt_s, out);
      continue;
    }
    last_us = c.time_us;
    estimator.step(c.input(dt_s), out);
    if (c.has_force) {
      for (std::size_t j = 0; j < est::kJaws; ++j) {
        const double e = out[j].force_n - c.measured_force_n[j];
        abs_err[j].push_back(std::fabs(e));
        if (out[j].flags & est::est_flags::kOutOfDistribution) ++ood[j];
        if (std::fabs(e) <= 2.0 * out[j].sigma_n) ++within2[j];
      }
    }
    if (!o.summary)
      std::printf("%.6f,%u,%s,%.9g,%.9g,%u,%s,%.9g,%.9g,%u\n", (c.time_us - t0) * 1e-6, c.sequence,
                  c.has_force ? std::to_string(c.measured_force_n[0]).c_str() : "", out[0].force_n,
                  out[0].sigma_n, out[0].flags,
                  c.has_force ? std::to_string(c.measured_force_n[1]).c_str() : "", out[1].force_n,
                  out[1].sigma_n, out[1].flags);
  }
  const char* names[] = {"left", "right"};
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    auto& a = abs_err[j];
    if (a.empty()) continue;
    double sum = 0.0, sum2 = 0.0;
    for (double v : a) sum += v, sum2 += v * v;
    const double n = static_cast<double>(a.size());
    const double mean = sum / n;
    std::sort(a.begin(), a.end());
    const double p99 = a[std::min(a.size() - 1, static_cast<std::size_t>(0.99 * n))];
    std::fprintf(o.summary ? stdout : stderr,
                 "%-5s jaw: %zu labelled cycles  |error| mean %.4f N  sd %.4f N  p99 %.4f N  max %.4f N  "
                 "rms %.4f N  within 2 sigma %.1f %%  out of distribution %.1f %%\n",
                 names[j], a.size(), mean, std::sqrt(std::max(0.0, sum2 / n - mean * mean)), p99, a.back(),
                 std::sqrt(sum2 / n), 100.0 * static_cast<double>(within2[j]) / n,
                 100.0 * static_cast<double>(ood[j]) / n);
  }
  return 0;
}

/// Comma-separated doubles of a line; false if a field is empty or not a complete number.
bool parseRow(const std::string& line, std::vector<double>& out) {
  out.clear();
  std::size_t pos = 0;
  while (true) {
    const std::size_t comma = line.find(',', pos);
    std::string field = line.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    while (!field.empty() && std::isspace(static_cast<unsigned char>(field.back()))) field.pop_back();
    std::size_t lead = 0;
    while (lead < field.size() && std::isspace(static_cast<unsigned char>(field[lead]))) ++lead;
    field.erase(0, lead);
    if (field.empty()) return false;
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(field.c_str(), &end);
    if (end != field.c_str() + field.size() || errno == ERANGE || !std::isfinite(v)) return false;
    out.push_back(v);
    if (comma == std::string::npos) return true;
    pos = comma + 1;
  }
}

int runPredict(const PredictOptions& o) {
  est::GpModel model;
  try {
    model = readModelFile(o.model);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "predict: %s\n", e.what());
    return kExitBadInput;
  }
  if (!o.log.empty()) return runPredictLog(o, model);
  const est::GpFeatureConfig& f = model.features;
  const bool gp3 = f.kind == est::EstimatorKind::kGp3;
  const bool needs_wrist = f.coupling_compensation || f.wrist_input;
  const std::size_t per_jaw = gp3 ? 3 : 2;
  const std::size_t columns = 2 * per_jaw + (needs_wrist ? 1 : 0);
  std::array<est::GpJawPredictor, est::kJaws> jaws;
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    std::string err;
    if (!jaws[j].load(model.jaws[j], o.float32 ? est::GpVarianceMode::kFloat32 : est::GpVarianceMode::kExact,
                      err)) {
      std::fprintf(stderr, "predict: %s: %s\n", o.model.c_str(), err.c_str());
      return kExitBadInput;
    }
  }
  std::string line;
  std::vector<double> v;
  std::size_t line_no = 0;
  bool first = true;
  if (o.header)
    std::printf(o.flags ? "mean_left,sigma_left,mean_right,sigma_right,ood_left,ood_right\n"
                        : "mean_left,sigma_left,mean_right,sigma_right\n");
  while (std::getline(std::cin, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    // A first line that is not numbers but has letters is the header.
    const bool header = first && !parseRow(line, v) && std::any_of(line.begin(), line.end(), [](char c) {
                          return std::isalpha(static_cast<unsigned char>(c));
                        });
    first = false;
    if (header) continue;
    if (!parseRow(line, v) || v.size() != columns) {
      std::fprintf(stderr, "predict: stdin:%zu: expected %zu comma-separated finite numbers (%s), got '%s'\n",
                   line_no, columns,
                   gp3 ? (needs_wrist ? "q_m,tau,qdot_m per jaw left then right, then q_wrist"
                                      : "q_m,tau,qdot_m per jaw left then right")
                       : (needs_wrist ? "q_m_left,tau_left,q_m_right,tau_right,q_wrist"
                                      : "q_m_left,tau_left,q_m_right,tau_right"),
                   line.c_str());
      return kExitBadInput;
    }
    const double q_wrist = needs_wrist ? v[columns - 1] : 0.0;
    est::GpPrediction p[est::kJaws];
    for (std::size_t j = 0; j < est::kJaws; ++j) {
      // The same input vector as est::GpFeatureBuilder builds from a cycle.
      est::GpVector x{};
      std::size_t d = 0;
      const double q_m = v[j * per_jaw];
      x[d++] = f.coupling_compensation ? q_m - f.coupling_rad_rad[j] * q_wrist : q_m;
      x[d++] = v[j * per_jaw + 1];
      if (gp3) x[d++] = v[j * per_jaw + 2];
      if (f.wrist_input) x[d++] = q_wrist;
      jaws[j].predict(x, p[j]);
    }
    if (o.flags)
      std::printf("%.9g,%.9g,%.9g,%.9g,%d,%d\n", p[0].mean_n, p[0].sigma_n, p[1].mean_n, p[1].sigma_n,
                  p[0].out_of_distribution ? 1 : 0, p[1].out_of_distribution ? 1 : 0);
    else
      std::printf("%.9g,%.9g,%.9g,%.9g\n", p[0].mean_n, p[0].sigma_n, p[1].mean_n, p[1].sigma_n);
  }
  return 0;
}

}  // namespace

void addPredictCommand(CLI::App& app) {
  auto opts = std::make_shared<PredictOptions>();
  auto* cmd = app.add_subcommand(
      "predict",
      "Predict grip forces with a GP model: CSV rows of raw inputs in SI units on stdin\n"
      "(GP2: q_m_left,tau_left,q_m_right,tau_right; GP3: q_m,tau,qdot_m per jaw, left then right;\n"
      "models with coupling compensation or wrist input take q_wrist [rad] as one more last column;\n"
      "a header line is allowed), rows of mean_left,sigma_left,mean_right,sigma_right [N] on stdout.\n"
      "sigma is the 1-sigma of a measured force: latent variance plus the sensor noise sigma_n^2.");
  cmd->add_option("model", opts->model, "model file written by 'gripforce train'")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_flag("--float32", opts->float32,
                "variance from the float32 inverse factor (its error bound: inspect)");
  cmd->add_option(
         "--log", opts->log,
         "instead of stdin: run the estimator over a candump log's cycles and print, per cycle, time, "
         "measured and estimated force, sigma and flags; error statistics go to stderr")
      ->check(CLI::ExistingFile);
  cmd->add_flag("--summary", opts->summary, "with --log: only the error statistics, on stdout");
  cmd->add_flag("--header", opts->header, "write a header line first");
  cmd->add_flag("--flags", opts->flags, "append ood_left,ood_right columns (1 = out of distribution)");
  cmd->callback([opts] {
    const int rc = runPredict(*opts);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace gripforce::cli
