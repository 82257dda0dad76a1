// SPDX-License-Identifier: MIT
// gripforce inspect: every stored field of a frozen GP model, as text or JSON.
#include <algorithm>
#include <cstdio>
#include <ctime>
#include <string>

#include "estimators/gp_features.hpp"
#include "estimators/gp_model_format.hpp"
#include "estimators/gp_predictor.hpp"
#include "tools/cli.hpp"
#include "tools/model_writer.hpp"
#include "tools/sha256.hpp"

namespace gripforce::cli {
namespace {

struct InspectOptions {
  std::string model;
  bool json = false;
};

std::string inputName(const est::GpFeatureConfig& f, std::size_t k) {
  return est::inputName(f.layout().input[k], f.coupling_compensation);
}

/// Length of the well-formed UTF-8 sequence at s[i] (1..4), or 0 if the bytes there are not one (a stray
/// continuation, an overlong form, a surrogate, beyond U+10FFFF, truncated).
std::size_t utf8Length(const std::string& s, std::size_t i) {
  const auto b = [&](std::size_t k) { return k < s.size() ? static_cast<unsigned char>(s[k]) : 0u; };
  const unsigned c = b(i);
  const auto cont = [&](std::size_t k) { return (b(k) & 0xC0u) == 0x80u; };
  if (c < 0x80) return 1;
  if (c >= 0xC2 && c <= 0xDF) return cont(i + 1) ? 2 : 0;
  if (c >= 0xE0 && c <= 0xEF) {
    const unsigned c1 = b(i + 1);
    if ((c == 0xE0 && c1 < 0xA0) || (c == 0xED && c1 > 0x9F)) return 0;  // overlong, surrogate
    return cont(i + 1) && cont(i + 2) ? 3 : 0;
  }
  if (c >= 0xF0 && c <= 0xF4) {
    const unsigned c1 = b(i + 1);
    if ((c == 0xF0 && c1 < 0x90) || (c == 0xF4 && c1 > 0x8F)) return 0;  // overlong, beyond U+10FFFF
    return cont(i + 1) && cont(i + 2) && cont(i + 3) ? 4 : 0;
  }
  return 0;
}

/// A C0/C1 control character or DEL: a terminal may act on it (escape sequences in a crafted model).
bool isControl(const std::string& s, std::size_t i, std::size_t len) {
  const auto c = static_cast<unsigned char>(s[i]);
  if (len == 1) return c < 0x20 || c == 0x7F;
  return len == 2 && c == 0xC2 && static_cast<unsigned char>(s[i + 1]) <= 0x9F;  // U+0080..U+009F
}

/// A provenance string for the terminal: controls and invalid bytes as \xNN, a backslash doubled.
std::string printable(const std::string& s) {
  std::string o;
  for (std::size_t i = 0; i < s.size();) {
    const std::size_t len = utf8Length(s, i);
    if (len == 0 || isControl(s, i, len)) {
      for (std::size_t k = 0; k < std::max<std::size_t>(len, 1); ++k) {
        char buf[8];
        std::snprintf(buf, sizeof buf, "\\x%02X", static_cast<unsigned char>(s[i + k]));
        o += buf;
      }
      i += std::max<std::size_t>(len, 1);
      continue;
    }
    if (s[i] == '\\') o += '\\';
    o.append(s, i, len);
    i += len;
  }
  return o;
}

/// A JSON string: valid UTF-8 whatever the bytes (an invalid byte becomes U+FFFD), controls escaped.
std::string jsonString(const std::string& s) {
  std::string o = "\"";
  for (std::size_t i = 0; i < s.size();) {
    const std::size_t len = utf8Length(s, i);
    if (len == 0) {
      o += "\\ufffd";
      ++i;
    } else if (isControl(s, i, len)) {
      char buf[8];
      const unsigned cp = len == 1 ? static_cast<unsigned char>(s[i]) : static_cast<unsigned char>(s[i + 1]);
      std::snprintf(buf, sizeof buf, "\\u%04x", cp);
      o += buf;
      i += len;
    } else {
      if (s[i] == '"' || s[i] == '\\') o += '\\';
      o.append(s, i, len);
      i += len;
    }
  }
  return o + "\"";
}

void jsonArray(const double* v, std::size_t n) {
  std::printf("[");
  for (std::size_t i = 0; i < n; ++i) std::printf(i ? ",%.17g" : "%.17g", v[i]);
  std::printf("]");
}

double float32Bound(const est::GpJawModel& m) {
  est::GpJawPredictor p;
  std::string err;
  return p.load(m, est::GpVarianceMode::kFloat32, err) ? p.latentVarianceBound() : -1.0;
}

void printText(const est::GpModel& model, const std::string& path, std::size_t bytes) {
  const auto& f = model.features;
  const auto& p = model.provenance;
  std::printf("model:            %s (%zu bytes, format version %u)\n", path.c_str(), bytes,
              est::kGpModelFormatVersion);
  std::printf("kind:             %s\n", est::toString(f.kind));
  std::printf("inputs:           %zu (", f.dims());
  for (std::size_t k = 0; k < f.dims(); ++k) std::printf(k ? ", %s" : "%s", inputName(f, k).c_str());
  std::printf(")\n");
  std::printf("coupling:         %s", f.coupling_compensation ? "q_m - c*q_wrist" : "none");
  if (f.coupling_compensation)
    std::printf(", c = %.9g (left), %.9g (right) rad/rad", f.coupling_rad_rad[0], f.coupling_rad_rad[1]);
  std::printf("\nwrist input:      %s\n", f.wrist_input ? "yes" : "no");
  if (f.rest_input == est::RestInput::kPlay)
    std::printf("rest input:       play: travel since the last reversal, saturated at S = %.9g rad\n",
                f.rest_travel_rad);
  else if (f.rest_input == est::RestInput::kTravelTorque)
    std::printf("rest input:       torque: tau averaged over the last L = %.9g rad of motor travel\n",
                f.rest_travel_rad);
  else
    std::printf("rest input:       no\n");
  std::printf("motors:           jaw left %u, jaw right %u, wrist %u\n", f.instrument.jaw_motor[0],
              f.instrument.jaw_motor[1], f.instrument.wrist_motor);
  std::printf("velocity filter:  sample_period_s %.9g, accel_noise_rad_s2 %.9g, position_noise_rad %.9g\n",
              f.velocity.sample_period_s, f.velocity.accel_noise_rad_s2, f.velocity.position_noise_rad);
  char when[64] = "?";
  const std::time_t t = static_cast<std::time_t>(p.created_unix_s);
  std::tm tm{};
  if (gmtime_r(&t, &tm)) std::strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", &tm);
  std::printf("created:          %s (%lld)\n", when, static_cast<long long>(p.created_unix_s));
  std::printf("tool version:     %s\ninstrument:       %s\nsource:           %s\nsource sha256:    %s\n",
              printable(p.tool_version).c_str(), printable(p.instrument).c_str(),
              printable(p.source_name).c_str(), toHex(p.source_sha256).c_str());
  const char* names[] = {"left", "right"};
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    const auto& m = model.jaws[j];
    std::printf("%s jaw:\n  N %zu\n  hyperparameters (standardised): sigma_f %.9g  sigma_n %.9g  l", names[j],
                m.size(), m.hyper.signal_sd, m.hyper.noise_sd);
    for (std::size_t k = 0; k < m.dims; ++k) std::printf(" %.9g", m.hyper.length_scale[k]);
    std::printf("\n  log marginal likelihood %.9g, training RMSE %.6g N\n", m.log_marginal_likelihood,
                m.train_rmse_n);
    for (std::size_t k = 0; k < m.dims; ++k)
      std::printf("  input %-24s mean %-14.9g scale %-14.9g range [%.9g, %.9g]\n", inputName(f, k).c_str(),
                  m.norm.input_mean[k], m.norm.input_scale[k], m.range_min[k], m.range_max[k]);
    std::printf("  output force_n               mean %-14.9g scale %.9g\n", m.norm.output_mean_n,
                m.norm.output_scale_n);
    std::printf("  OOD: range margin %.4g of the range, latent sigma above %.6g N\n", m.range_margin,
                m.ood_latent_sd_n);
    std::printf("  sigma of the true force: kappa %.6g, sensor noise %.6g N (docs/gp.md, 'Honest sigma')\n",
                m.sigma_scale, m.sensor_noise_sd_n);
    std::printf("  float32 variance bound %.3g N^2\n", float32Bound(m));
    std::printf("  probes (input -> mean N, sigma N):\n");
    for (const auto& q : m.probes) {
      std::printf("   ");
      for (std::size_t k = 0; k < m.dims; ++k) std::printf(" %.9g", q.input[k]);
      std::printf(" -> %.9g, %.9g\n", q.mean_n, q.sigma_n);
    }
  }
}

void printJson(const est::GpModel& model, std::size_t bytes) {
  const auto& f = model.features;
  const auto& p = model.provenance;
  std::printf("{\"format_version\":%u,\"bytes\":%zu,\"kind\":\"%s\",\"dims\":%zu,\"inputs\":[",
              est::kGpModelFormatVersion, bytes, est::toString(f.kind), f.dims());
  for (std::size_t k = 0; k < f.dims(); ++k) std::printf(k ? ",\"%s\"" : "\"%s\"", inputName(f, k).c_str());
  std::printf("],\"coupling_compensation\":%s,\"coupling_rad_rad\":[%.17g,%.17g],\"wrist_input\":%s,",
              f.coupling_compensation ? "true" : "false", f.coupling_rad_rad[0], f.coupling_rad_rad[1],
              f.wrist_input ? "true" : "false");
  std::printf("\"rest_input\":\"%s\",\"rest_travel_rad\":%.17g,", est::toString(f.rest_input),
              f.rest_travel_rad);
  std::printf("\"jaw_motor\":[%u,%u],\"wrist_motor\":%u,", f.instrument.jaw_motor[0],
              f.instrument.jaw_motor[1], f.instrument.wrist_motor);
  std::printf(
      "\"velocity_filter\":{\"sample_period_s\":%.17g,\"accel_noise_rad_s2\":%.17g,\"position_noise_rad\":%."
      "17g},",
      f.velocity.sample_period_s, f.velocity.accel_noise_rad_s2, f.velocity.position_noise_rad);
  std::printf(
      "\"provenance\":{\"created_unix_s\":%lld,\"tool_version\":%s,\"instrument\":%s,\"source_name\":%s,"
      "\"source_sha256\":\"%s\"},\"jaws\":[",
      static_cast<long long>(p.created_unix_s), jsonString(p.tool_version).c_str(),
      jsonString(p.instrument).c_str(), jsonString(p.source_name).c_str(), toHex(p.source_sha256).c_str());
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    const auto& m = model.jaws[j];
    const std::size_t d = m.dims;
    std::printf("%s{\"jaw\":\"%s\",\"n\":%zu,\"signal_sd\":%.17g,\"noise_sd\":%.17g,\"length_scale\":",
                j ? "," : "", j ? "right" : "left", m.size(), m.hyper.signal_sd, m.hyper.noise_sd);
    jsonArray(m.hyper.length_scale.data(), d);
    std::printf(",\"input_mean\":");
    jsonArray(m.norm.input_mean.data(), d);
    std::printf(",\"input_scale\":");
    jsonArray(m.norm.input_scale.data(), d);
    std::printf(",\"output_mean_n\":%.17g,\"output_scale_n\":%.17g,\"range_min\":", m.norm.output_mean_n,
                m.norm.output_scale_n);
    jsonArray(m.range_min.data(), d);
    std::printf(",\"range_max\":");
    jsonArray(m.range_max.data(), d);
    std::printf(
        ",\"range_margin\":%.17g,\"ood_latent_sd_n\":%.17g,\"sigma_scale\":%.17g,\"sensor_noise_sd_n\":%.17g,"
        "\"log_marginal_likelihood\":%.17g,\"train_rmse_n\":%.17g,\"float32_variance_bound_n2\":%.17g,"
        "\"probes\":[",
        m.range_margin, m.ood_latent_sd_n, m.sigma_scale, m.sensor_noise_sd_n, m.log_marginal_likelihood,
        m.train_rmse_n, float32Bound(m));
    for (std::size_t q = 0; q < m.probes.size(); ++q) {
      std::printf("%s{\"input\":", q ? "," : "");
      jsonArray(m.probes[q].input.data(), d);
      std::printf(",\"mean_n\":%.17g,\"sigma_n\":%.17g}", m.probes[q].mean_n, m.probes[q].sigma_n);
    }
    std::printf("],\"training_inputs\":[");
    for (std::size_t i = 0; i < m.size(); ++i) {
      if (i) std::printf(",");
      jsonArray(&m.inputs[i * d], d);
    }
    std::printf("],\"training_targets_n\":");
    jsonArray(m.targets.data(), m.size());
    std::printf("}");
  }
  std::printf("]}\n");
}

}  // namespace

void addInspectCommand(CLI::App& app) {
  auto opts = std::make_shared<InspectOptions>();
  auto* cmd =
      app.add_subcommand("inspect", "Print every stored field of a GP model file (validated on load)");
  cmd->add_option("model", opts->model, "model file written by 'gripforce train'")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_flag("--json", opts->json, "JSON, including the training inputs and targets");
  cmd->callback([opts] {
    est::GpModel model;
    try {
      model = readModelOrThrow(opts->model);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "inspect: %s\n", e.what());
      throw CLI::RuntimeError(kExitBadInput);
    }
    const std::size_t bytes = est::serialiseGpModel(model).size();
    if (opts->json)
      printJson(model, bytes);
    else
      printText(model, opts->model, bytes);
  });
}

}  // namespace gripforce::cli
