// SPDX-License-Identifier: MIT
// gripforce predict: CSV of raw GP inputs on stdin, mean and sigma of both jaws on stdout.
#include <array>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#include "estimators/gp_features.hpp"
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

/// Where a row failed to parse: 1-based character column and field number, and why.
struct RowError {
  std::size_t column = 0;
  std::size_t field = 0;
  std::string what;
};

/// A field with its surrounding blanks removed, and the column of its first character (1-based).
std::string trimmedField(const std::string& line, std::size_t begin, std::size_t end, std::size_t& column) {
  while (begin < end && std::isspace(static_cast<unsigned char>(line[begin]))) ++begin;
  while (end > begin && std::isspace(static_cast<unsigned char>(line[end - 1]))) --end;
  column = begin + 1;
  return line.substr(begin, end - begin);
}

/// Comma-separated doubles of a line; false (with where and why) if a field is empty or not a complete finite
/// number.
bool parseRow(const std::string& line, std::vector<double>& out, RowError& error) {
  out.clear();
  std::size_t pos = 0;
  while (true) {
    const std::size_t comma = line.find(',', pos);
    const std::size_t end = comma == std::string::npos ? line.size() : comma;
    std::size_t column = 0;
    const std::string field = trimmedField(line, pos, end, column);
    error = RowError{column, out.size() + 1, ""};
    if (field.empty()) {
      error.what = "empty field";
      return false;
    }
    char* stop = nullptr;
    const double v = std::strtod(field.c_str(), &stop);
    // ERANGE alone is an underflow to a subnormal or zero: a valid, tiny input. Overflow gives inf.
    if (stop != field.c_str() + field.size() || !std::isfinite(v)) {
      error.what = "'" + field + "' is not a finite number";
      return false;
    }
    out.push_back(v);
    if (comma == std::string::npos) return true;
    pos = comma + 1;
  }
}

/// The documented input columns of a model (docs/gp.md, "Prediction"): the only header names accepted.
std::vector<std::string> inputColumns(bool gp3, bool wrist) {
  std::vector<std::string> names;
  for (const char* jaw : {"left", "right"}) {
    names.push_back(std::string("q_m_") + jaw);
    names.push_back(std::string("tau_") + jaw);
    if (gp3) names.push_back(std::string("qdot_m_") + jaw);
  }
  if (wrist) names.emplace_back("q_wrist");
  return names;
}

/// True if the line is exactly the header of `names` (blanks around a name allowed).
bool isHeader(const std::string& line, const std::vector<std::string>& names) {
  std::size_t pos = 0;
  for (std::size_t i = 0; i < names.size(); ++i) {
    const std::size_t comma = line.find(',', pos);
    const bool last = i + 1 == names.size();
    if (last != (comma == std::string::npos)) return false;
    std::size_t column = 0;
    if (trimmedField(line, pos, last ? line.size() : comma, column) != names[i]) return false;
    pos = comma + 1;
  }
  return true;
}

std::string joined(const std::vector<std::string>& names) {
  std::string s;
  for (const std::string& n : names) s += (s.empty() ? "" : ",") + n;
  return s;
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
  const std::vector<std::string> names = inputColumns(gp3, needs_wrist);
  const std::string expected = joined(names);
  // The rest input is a function of the motor position history: rows are taken as consecutive cycles.
  std::array<est::RestInputOperator, est::kJaws> rest{
      est::RestInputOperator(f.rest_input, f.rest_travel_rad),
      est::RestInputOperator(f.rest_input, f.rest_travel_rad)};
  std::string line;
  std::vector<double> v;
  RowError error;
  std::size_t line_no = 0;
  bool first = true;
  if (o.header)
    std::printf(o.flags ? "mean_left,sigma_left,mean_right,sigma_right,ood_left,ood_right\n"
                        : "mean_left,sigma_left,mean_right,sigma_right\n");
  while (std::getline(std::cin, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    // Only the first line may be a header, and only with the documented names: any other line that does not
    // parse is an error (a typo in the first row must not silently drop it).
    const bool header = first && isHeader(line, names);
    first = false;
    if (header) continue;
    if (!parseRow(line, v, error)) {
      std::fprintf(stderr,
                   "predict: stdin:%zu:%zu: field %zu: %s (expected %zu comma-separated finite numbers "
                   "%s, or that header on the first line)\n",
                   line_no, error.column, error.field, error.what.c_str(), columns, expected.c_str());
      return kExitBadInput;
    }
    if (v.size() != columns) {
      std::fprintf(stderr,
                   "predict: stdin:%zu:%zu: expected %zu comma-separated finite numbers (%s), got %zu\n",
                   line_no, line.size() + 1, columns, expected.c_str(), v.size());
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
      if (f.rest_input != est::RestInput::kNone && d < est::kGpMaxDims)
        x[d++] = rest[j].update(q_m, v[j * per_jaw + 1]);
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
      "models with a rest input compute it from q_m and tau themselves, so their rows must be consecutive\n"
      "cycles from the first (the operator starts at the first row);\n"
      "an optional first line may name those columns, as q_m_left,tau_left,q_m_right,tau_right, with\n"
      "qdot_m_left and qdot_m_right after each jaw's tau for GP3 and q_wrist last (docs/gp.md); any other\n"
      "line that does not parse is an error naming its line and column, exit 2),\n"
      "rows of mean_left,sigma_left,mean_right,sigma_right [N] on stdout.\n"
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
