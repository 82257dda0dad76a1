// SPDX-License-Identifier: MIT
// gripforce predict: CSV of raw GP inputs on stdin, mean and sigma of both jaws on stdout.
#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#include "estimators/gp_predictor.hpp"
#include "tools/cli.hpp"
#include "tools/model_writer.hpp"

namespace gripforce::cli {
namespace {

struct PredictOptions {
  std::string model;
  bool float32 = false;
  std::string variance = "exact";
  bool flags = false;
  bool header = false;
};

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
    const double v = std::strtod(field.c_str(), &end);
    // ERANGE alone is an underflow to a subnormal or zero: a valid, tiny input. Overflow gives inf.
    if (end != field.c_str() + field.size() || !std::isfinite(v)) return false;
    out.push_back(v);
    if (comma == std::string::npos) return true;
    pos = comma + 1;
  }
}

int runPredict(const PredictOptions& o) {
  est::GpModel model;
  try {
    model = readModelOrThrow(o.model);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "predict: %s\n", e.what());
    return kExitBadInput;
  }
  const est::GpFeatureConfig& f = model.features;
  const bool gp3 = f.kind == est::EstimatorKind::kGp3;
  const bool needs_wrist = f.coupling_compensation || f.wrist_input;
  const std::size_t per_jaw = gp3 ? 3 : 2;
  const std::size_t columns = 2 * per_jaw + (needs_wrist ? 1 : 0);
  est::GpVarianceMode mode = est::GpVarianceMode::kExact;
  if (!est::parseVarianceMode(o.variance, mode)) {
    std::fprintf(stderr, "predict: --variance %s: not one of exact, float32, grid\n", o.variance.c_str());
    return kExitBadInput;
  }
  if (o.float32) mode = est::GpVarianceMode::kFloat32;
  std::array<est::GpJawPredictor, est::kJaws> jaws;
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    std::string err;
    if (!jaws[j].load(model.jaws[j], mode, err)) {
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
      "sigma is the 1-sigma of a measured force: latent variance plus the sensor noise sigma_n^2.\n"
      "To run an estimator over a candump log and score it, use 'gripforce eval' (--write-csv for per-cycle "
      "rows).");
  cmd->add_option("model", opts->model, "model file written by 'gripforce train'")
      ->required()
      ->check(CLI::ExistingFile);
  auto* variance =
      cmd->add_option("--variance", opts->variance,
                      "how sigma is computed: exact (float64 factor), float32 (float32 inverse factor, "
                      "its error bound: inspect) or grid (constant-time table, |sigma error| <= 1 % "
                      "of sigma_n, GP2/GP3 only; prior sigma outside the training box)")
          ->check(CLI::IsMember({"exact", "float32", "grid"}))
          ->capture_default_str();
  cmd->add_flag("--float32", opts->float32, "the same as --variance float32")->excludes(variance);
  cmd->add_flag("--header", opts->header, "write a header line first");
  cmd->add_flag("--flags", opts->flags, "append ood_left,ood_right columns (1 = out of distribution)");
  cmd->callback([opts] {
    const int rc = runPredict(*opts);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace gripforce::cli
