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

  // The truth first: without it there is nothing to score, whatever the estimator.
  std::vector<TruthRow> truth;
  std::string truth_name = o.truth;
  if (truth_name.empty() && !o.sensor_truth && std::filesystem::exists(o.log + ".truth.csv")) {
    truth_name = o.log + ".truth.csv";
  }
  if (!truth_name.empty()) {
    truth = readTruthCsv(truth_name);
    if (truth.empty()) {
      std::fprintf(stderr, "eval: %s: no rows: nothing to score against\n", truth_name.c_str());
      return kExitBadInput;
    }
    std::fprintf(
        report,
        "truth: %s (the recording's truth CSV: noise-free if simulated, a reference sensor if imported)\n",
        truth_name.c_str());
  } else {
    truth = truthFromSensorFrames(records, config.protocol);
    if (truth.empty()) {
      std::fprintf(
          stderr,
          "eval: %s has no force-sensor frames (ID 0x%X) and no truth CSV (%s.truth.csv): nothing to "
          "score against; record with the instrumented gripper on the bus (candump filter "
          "%X:7FF, docs/robot.md), or pass --truth CSV\n",
          o.log.c_str(), config.protocol.sensor_id, o.log.c_str(), config.protocol.sensor_id);
      return kExitBadInput;
    }
    std::fprintf(report, "truth: the force-sensor frames (0x%X) of %s (measured, with sensor noise)\n",
                 config.protocol.sensor_id, o.log.c_str());
  }

  // The offline replay: scored itself, or the reference a capture is aligned to.
  const bool capture = !o.forces.empty();
  if (o.model.empty() && o.estimator != "dynamic_ukf" && !(capture && !o.config.empty())) {
    if (capture) {
      std::fprintf(stderr,
                   "eval: --forces: give the model gripforced ran (--model MODEL, or -c with its [estimator] "
                   "model_path): the capture is placed on LOG's cycles by comparing its forces with the "
                   "offline replay's\n");
    } else {
      std::fprintf(stderr, "eval: give --model MODEL (or --forces CAPTURE to score a daemon's output)\n");
    }
    return kExitBadInput;
  }
  if (!o.model.empty()) config.estimator.model_path = o.model;
  if (o.estimator == "auto") {
    if (!o.model.empty() || config.estimator.kind != est::EstimatorKind::kDynamicUkf) {
      const est::GpModel m = readModelOrThrow(config.estimator.model_path);
      config.estimator.kind = m.features.kind;
    }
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
  std::unique_ptr<est::Estimator> estimator =
      daemon::buildEstimator(config, config.estimator.model_path, error);
  if (!estimator) {
    std::fprintf(stderr, "eval: %s\n", error.c_str());
    return kExitBadInput;
  }
  const double period_us = static_cast<double>(config.loop.control_period_us);
  std::vector<EstimateRow> outputs = replayOffline(records, config, estimator.get());
  if (outputs.empty()) {
    std::fprintf(stderr, "eval: %s has no motor cycles (IDs 0x%X..0x%X): nothing to estimate\n",
                 o.log.c_str(), config.protocol.motor_base_id,
                 config.protocol.motor_base_id + static_cast<std::uint32_t>(drv::kMotorCount) - 1);
    return kExitBadInput;
  }
  std::vector<long> placed = matchTruth(outputs, truth, period_us);
  if (!capture) {
    std::fprintf(report, "offline %s over %s: %zu output cycles\n", est::toString(config.estimator.kind),
                 o.log.c_str(), outputs.size());
  } else {
    std::uint64_t unpaired = 0;
    std::vector<EstimateRow> captured =
        readCapturedForces(drv::readCandumpLog(o.forces), config.protocol, unpaired);
    if (captured.empty()) {
      std::fprintf(stderr,
                   "eval: %s has no force frames (IDs 0x%X, 0x%X, left then right of one sequence; %llu "
                   "unpaired): not a capture of gripforced's output; capture it with candump -l "
                   "IFACE,%X:7FF,%X:7FF\n",
                   o.forces.c_str(), config.protocol.force_left_id, config.protocol.force_right_id,
                   static_cast<unsigned long long>(unpaired), config.protocol.force_left_id,
                   config.protocol.force_right_id);
      return kExitBadInput;
    }
    std::fprintf(report, "capture %s: %zu force-frame pairs, %llu unpaired frames\n", o.forces.c_str(),
                 captured.size(), static_cast<unsigned long long>(unpaired));
    const CaptureAlignment a = alignCapture(captured, outputs);
    if (!a.error.empty()) {
      std::fflush(report);  // the capture line above, then why it is refused
      std::fprintf(stderr, "eval: %s not aligned to the offline %s replay of %s: %s\n", o.forces.c_str(),
                   est::toString(config.estimator.kind), o.log.c_str(), a.error.c_str());
      return kExitBadInput;
    }
    std::uint64_t rows_placed = 0;
    for (const long k : a.reference_index) {
      if (k >= 0) ++rows_placed;
    }
    std::fprintf(
        report,
        "aligned to the offline %s replay: first placed captured cycle = cycle %ld of %s (offset %ld "
        "cycles); "
        "%zu of %zu runs placed, %llu of %zu rows (runs of < %llu valid jaw outputs are left unmatched); "
        "%.1f %% of %llu valid jaw outputs agree within %.3f N (best rejected placement %.1f %%); capture "
        "period %.0f us\n",
        est::toString(config.estimator.kind), a.first_index, o.log.c_str(), a.first_index, a.placed_segments,
        a.segments, static_cast<unsigned long long>(rows_placed), captured.size(),
        static_cast<unsigned long long>(kAlignMinCompared),
        100.0 * static_cast<double>(a.agreeing) / static_cast<double>(a.compared),
        static_cast<unsigned long long>(a.compared), kAlignToleranceN, 100.0 * a.runner_up,
        a.capture_period_us);
    std::vector<long> via(captured.size(), -1);  // capture row -> offline row -> its truth row
    for (std::size_t i = 0; i < captured.size(); ++i) {
      if (a.reference_index[i] >= 0) via[i] = placed[static_cast<std::size_t>(a.reference_index[i])];
    }
    outputs = std::move(captured);
    placed = std::move(via);
  }
  const Evaluation e = evaluatePlaced(outputs, placed, truth);
  if (e.jaw[0].valid + e.jaw[1].valid == 0) {  // never a table of zeros
    std::fprintf(
        stderr,
        "eval: nothing scored: of %llu outputs %llu matched a truth row (of %llu); of those, jaw "
        "outputs not valid: left %llu, right %llu; valid but without truth (NaN): left %llu, right %llu\n",
        static_cast<unsigned long long>(e.outputs), static_cast<unsigned long long>(e.matched),
        static_cast<unsigned long long>(e.truth_rows), static_cast<unsigned long long>(e.jaw[0].invalid),
        static_cast<unsigned long long>(e.jaw[1].invalid), static_cast<unsigned long long>(e.jaw[0].no_truth),
        static_cast<unsigned long long>(e.jaw[1].no_truth));
    return kExitBadInput;
  }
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
  if (!o.write_csv.empty()) writeEstimateCsv(o.write_csv, outputs, placed, truth);
  return 0;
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
  cmd->add_option(
         "--forces", o->forces,
         "Score this capture of gripforced's force frames (candump -l) instead: placed on LOG's cycles "
         "by comparing its forces with the offline replay's (the daemon's model: -m, or -c), refused "
         "when that is ambiguous or they disagree")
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
