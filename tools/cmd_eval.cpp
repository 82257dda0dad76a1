// SPDX-License-Identifier: MIT
// gripforce eval: accuracy of an estimator on a recording (the seed's Table II), either run offline through
// the daemon's own cycle code, or read from the force frames gripforced wrote into a capture.
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "daemon/daemon_config.hpp"
#include "daemon/estimator_factory.hpp"
#include "drivers/candump_log.hpp"
#include "drivers/config_toml.hpp"
#include "drivers/output_file.hpp"
#include "estimators/gp_model.hpp"
#include "tools/cli.hpp"
#include "tools/evaluation.hpp"
#include "tools/model_writer.hpp"

namespace gripforce::cli {
namespace {

struct EvalOptions {
  std::string log;
  std::string model;
  std::string config;
  std::string estimator = "auto";
  std::string forces;
  std::string truth;
  bool sensor_truth = false;
  std::string write_forces;
  std::string write_csv;
};

int runEval(const EvalOptions& o) {
  // Refused before the replay, not after: a target that cannot be replaced, an input as output, or both
  // outputs on standard output.
  // LOG.truth.csv counts as an input whether or not it is read: it belongs to the recording.
  const std::vector<std::string> inputs = {o.log, o.log + ".truth.csv", o.model, o.config, o.forces, o.truth};
  for (const std::string& path : {o.write_forces, o.write_csv}) {
    if (path.empty()) continue;
    if (const std::string problem = drv::outputProblem(path, inputs); !problem.empty())
      throw std::runtime_error(problem);
  }
  const bool forces_to_stdout = drv::isStdoutPath(o.write_forces);
  const bool csv_to_stdout = drv::isStdoutPath(o.write_csv);
  if (forces_to_stdout && csv_to_stdout)
    throw std::runtime_error(
        "--write-forces - and --write-csv -: only one of them can go to standard output");
  // With data on standard output, the report goes to standard error.
  FILE* const report = forces_to_stdout || csv_to_stdout ? stderr : stdout;
  daemon::DaemonConfig config;
  if (!o.config.empty()) config = daemon::loadDaemonConfig(o.config);
  const std::vector<drv::CandumpRecord> records = drv::readCandumpLog(o.log);

  std::vector<EstimateRow> outputs;
  std::unique_ptr<est::Estimator> estimator;
  if (!o.forces.empty()) {
    std::uint64_t unpaired = 0;
    outputs = readCapturedForces(drv::readCandumpLog(o.forces), config.protocol, unpaired);
    std::fprintf(report, "capture %s: %zu force-frame pairs, %llu unpaired frames\n", o.forces.c_str(),
                 outputs.size(), static_cast<unsigned long long>(unpaired));
  } else {
    if (o.model.empty() && o.estimator != "dynamic_ukf") {
      std::fprintf(stderr, "eval: give --model MODEL (or --forces CAPTURE to score a daemon's output)\n");
      return kExitBadInput;
    }
    if (!o.model.empty()) config.estimator.model_path = o.model;
    if (o.estimator == "auto") {
      const est::GpModel m = readModelOrThrow(config.estimator.model_path);
      config.estimator.kind = m.features.kind;
    } else {
      const std::optional<est::EstimatorKind> kind = est::estimatorKindFromString(o.estimator);
      if (kind) config.estimator.kind = *kind;
      if (!kind) {
        std::fprintf(stderr, "eval: --estimator %s: expected auto, gp2, gp3, gp2ukf, gp3ukf or dynamic_ukf\n",
                     o.estimator.c_str());
        return kExitBadInput;
      }
    }
    std::string error;
    estimator = daemon::buildEstimator(config, config.estimator.model_path, error);
    if (!estimator) {
      std::fprintf(stderr, "eval: %s\n", error.c_str());
      return kExitBadInput;
    }
    outputs = replayOffline(records, config, estimator.get());
    std::fprintf(report, "offline %s over %s: %zu output cycles\n", est::toString(config.estimator.kind),
                 o.log.c_str(), outputs.size());
  }

  std::vector<TruthRow> truth;
  std::string truth_name = o.truth;
  if (truth_name.empty() && !o.sensor_truth && std::filesystem::exists(o.log + ".truth.csv")) {
    truth_name = o.log + ".truth.csv";
  }
  if (!truth_name.empty()) {
    truth = readTruthCsv(truth_name);
    std::fprintf(
        report,
        "truth: %s (the recording's truth CSV: noise-free if simulated, a reference sensor if imported)\n",
        truth_name.c_str());
  } else {
    truth = truthFromSensorFrames(records, config.protocol);
    std::fprintf(report, "truth: the force-sensor frames (0x%X) of %s (measured, with sensor noise)\n",
                 config.protocol.sensor_id, o.log.c_str());
  }
  const Evaluation e = evaluate(outputs, truth, static_cast<double>(config.loop.control_period_us));
  std::fprintf(report, "%s", formatEvaluation(e).c_str());

  if (!o.write_forces.empty()) {
    drv::OutputFile out;  // an old file stays as it was unless the whole log is written
    if (!out.open(o.write_forces)) throw std::runtime_error(out.error());
    for (const EstimateRow& row : outputs) {
      for (const auto& f : row.frames) {
        drv::CanFrame stamped = f;
        stamped.time_us = row.time_us;
        if (!drv::writeCandumpLine(out, stamped, "vcan0")) throw std::runtime_error(out.error());
      }
    }
    if (!out.commit()) throw std::runtime_error(out.error());
  }
  if (!o.write_csv.empty()) {
    writeEstimateCsv(o.write_csv, outputs, truth, static_cast<double>(config.loop.control_period_us));
  }
  return (e.jaw[0].valid + e.jaw[1].valid) > 0 ? 0 : 1;
}

}  // namespace

void addEvalCommand(CLI::App& app) {
  auto o = std::make_shared<EvalOptions>();
  auto* cmd = app.add_subcommand("eval",
                                 "Accuracy on a recording: mean, SD, 99th percentile and max of |estimate - "
                                 "truth| per jaw (seed Table II).\n"
                                 "Offline: runs the estimator over LOG with gripforced's own cycle code. "
                                 "With --forces: scores the force\n"
                                 "frames gripforced wrote into a capture. Truth: LOG.truth.csv if present, "
                                 "else LOG's force-sensor frames.");
  cmd->add_option("log", o->log, "Input recording (candump -l log with motor and force-sensor frames)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("-m,--model", o->model, "Frozen model (gripforce train)")->check(CLI::ExistingFile);
  cmd->add_option("-c,--config", o->config, "gripforced.toml for the protocol map and estimator settings")
      ->check(CLI::ExistingFile);
  cmd->add_option("--estimator", o->estimator, "auto (from the model), gp2, gp3, gp2ukf, gp3ukf, dynamic_ukf")
      ->capture_default_str();
  cmd->add_option("--forces", o->forces, "Score this capture of gripforced's force frames instead of running")
      ->check(CLI::ExistingFile);
  cmd->add_option("--truth", o->truth, "Truth CSV (columns seq, force_true_l_n, force_true_r_n)")
      ->check(CLI::ExistingFile);
  cmd->add_flag("--sensor-truth", o->sensor_truth,
                "Score against the force-sensor frames even if a truth CSV exists");
  cmd->add_option("--write-forces", o->write_forces,
                  "Write the offline force frames as a candump -l log ('-': standard output, the report then "
                  "goes to standard error)");
  cmd->add_option(
      "--write-csv", o->write_csv,
      "Write one CSV row per output cycle: time_us, seq, force, sigma and flags per jaw, and the "
      "truth it was scored against ('-': standard output, the report then goes to standard error)");
  cmd->callback([o] {
    int rc = 0;
    try {
      rc = runEval(*o);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "eval: %s\n", e.what());
      rc = kExitBadInput;
    }
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace gripforce::cli
