// SPDX-License-Identifier: MIT
// gripforce eval: accuracy of an estimator on a recording (the seed's Table II), either run offline through
// the daemon's own cycle code, or read from the force frames gripforced wrote into a capture.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "daemon/daemon_config.hpp"
#include "daemon/estimator_factory.hpp"
#include "drivers/candump_log.hpp"
#include "drivers/config_toml.hpp"
#include "drivers/output_file.hpp"
#include "estimators/gp_model.hpp"
#include "estimators/session_offset.hpp"
#include "tools/cli.hpp"
#include "tools/eval_report.hpp"
#include "tools/evaluation.hpp"
#include "tools/gp_dataset.hpp"
#include "tools/log_cycles.hpp"
#include "tools/model_writer.hpp"
#include "tools/sha256.hpp"

namespace gripforce::cli {
namespace {

struct EvalOptions {
  std::vector<std::string> logs;
  std::vector<std::string> models;
  std::string config;
  std::string estimator = "auto";
  std::string forces;
  std::string truth;
  bool sensor_truth = false;
  std::string write_forces;
  std::string write_csv;
  std::string out;
  bool force = false;
  bool no_figures = false;
  double zero_force_n = kZeroForceN;
};

/// One estimator of the run, with the model it runs on ("" = none).
struct Planned {
  est::EstimatorKind kind = est::EstimatorKind::kNone;
  std::string model;
};

std::vector<std::string> splitList(const std::string& s) {
  std::vector<std::string> out;
  std::size_t begin = 0;
  while (begin <= s.size()) {
    const std::size_t comma = std::min(s.find(',', begin), s.size());
    out.push_back(s.substr(begin, comma - begin));
    begin = comma + 1;
  }
  return out;
}

/// The estimators to run and their models; "" and an error message when they cannot be matched.
std::vector<Planned> planEstimators(const EvalOptions& o, const daemon::DaemonConfig& config,
                                    std::string& error) {
  std::vector<Planned> plan;
  // The models' kinds, read once.
  std::vector<est::EstimatorKind> model_kind;
  for (const std::string& m : o.models) model_kind.push_back(readModelOrThrow(m).features.kind);
  if (o.estimator == "auto") {
    if (!o.models.empty()) {
      for (std::size_t i = 0; i < o.models.size(); ++i) plan.push_back({model_kind[i], o.models[i]});
    } else {
      plan.push_back({config.estimator.kind, config.estimator.model_path});
      if (config.estimator.kind != est::EstimatorKind::kDynamicUkf)
        plan.back().kind = readModelOrThrow(config.estimator.model_path).features.kind;
    }
    return plan;
  }
  for (const std::string& name : splitList(o.estimator)) {
    const std::optional<est::EstimatorKind> kind = est::estimatorKindFromString(name);
    if (!kind) {
      error = "--estimator " + name +
              ": expected auto, or a comma-separated list of gp2, gp3, gp2ukf, gp3ukf, "
              "dynamic_ukf";
      return {};
    }
    for (const Planned& p : plan) {
      if (p.kind == *kind) {
        error = "--estimator " + o.estimator + ": " + name + " named twice";
        return {};
      }
    }
    Planned p{*kind, ""};
    const est::EstimatorKind wanted = est::gpModelKind(*kind);
    if (wanted == est::EstimatorKind::kNone) {
      // dynamic_ukf: physical parameters, no model
    } else if (o.models.size() == 1) {
      p.model = o.models[0];  // one model for every GP estimator: buildEstimator checks its kind
    } else if (o.models.empty()) {
      p.model = config.estimator.model_path;
    } else {
      std::string given;
      for (std::size_t i = 0; i < o.models.size(); ++i) {
        given += (i > 0 ? ", " : "") + o.models[i] + " (" + est::toString(model_kind[i]) + ")";
        if (model_kind[i] != wanted) continue;
        if (!p.model.empty()) {
          error = name + ": two " + std::string(est::toString(wanted)) + " models given, " + p.model +
                  " and " + o.models[i] +
                  ": give one model per kind (run eval once per model to compare two)";
          return {};
        }
        p.model = o.models[i];
      }
      if (p.model.empty()) {
        error =
            name + " needs a " + std::string(est::toString(wanted)) + " model; the models given are " + given;
        return {};
      }
    }
    plan.push_back(p);
  }
  return plan;
}

/// Refuses an --out directory that holds anything, unless --force; with `create`, creates it.
void prepareOutDir(const std::string& dir, bool force, bool create) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(dir, ec)) {
    if (!fs::is_directory(dir, ec))
      throw std::runtime_error("--out " + dir + ": exists and is not a directory");
    if (!fs::is_empty(dir, ec) && !force)
      throw std::runtime_error(
          "--out " + dir +
          ": not empty; give an empty or new directory, or --force to replace the report's "
          "files in it (other files are left alone)");
    return;
  }
  if (!create) return;
  fs::create_directories(dir, ec);
  if (ec) throw std::runtime_error("--out " + dir + ": " + ec.message());
}

/// One test log, read, with its truth.
struct LogInput {
  std::string path;
  std::vector<drv::CandumpRecord> records;
  std::vector<TruthRow> truth;
  std::string truth_csv;     ///< the truth CSV read, or empty: the force-sensor frames
  std::string truth_source;  ///< what the truth is, for the report
};

/// The truth of `in`: --truth, LOG.truth.csv, or the log's force-sensor frames. 0, or the exit code after
/// saying why there is none: without truth there is nothing to score, whatever the estimator.
int readLogTruth(const EvalOptions& o, const daemon::DaemonConfig& config, LogInput& in) {
  in.truth_csv = o.truth;
  if (in.truth_csv.empty() && !o.sensor_truth && std::filesystem::exists(in.path + ".truth.csv"))
    in.truth_csv = in.path + ".truth.csv";
  if (!in.truth_csv.empty()) {
    in.truth = readTruthCsv(in.truth_csv);
    if (in.truth.empty()) {
      std::fprintf(stderr, "eval: %s: no rows: nothing to score against\n", in.truth_csv.c_str());
      return kExitBadInput;
    }
    in.truth_source = in.truth_csv +
                      " (the recording's truth CSV: noise-free if simulated, a reference sensor if "
                      "imported)";
    return 0;
  }
  in.truth = truthFromSensorFrames(in.records, config.protocol);
  if (in.truth.empty()) {
    std::fprintf(stderr,
                 "eval: %s has no force-sensor frames (ID 0x%X) and no truth CSV (%s.truth.csv): nothing to "
                 "score against; record with the instrumented gripper on the bus (candump filter "
                 "%X:7FF, docs/robot.md), or pass --truth CSV\n",
                 in.path.c_str(), config.protocol.sensor_id, in.path.c_str(), config.protocol.sensor_id);
    return kExitBadInput;
  }
  in.truth_source = fmt::format("the force-sensor frames (0x{:X}) of {} (measured, with sensor noise)",
                                config.protocol.sensor_id, in.path);
  return 0;
}

std::string digest(const std::string& path) { return path.empty() ? std::string() : toHex(sha256File(path)); }

int runEval(const EvalOptions& o) {
  // Refused before the replay, not after: a target that cannot be replaced, an input as output, or both
  // outputs on standard output.
  // LOG.truth.csv counts as an input whether or not it is read: it belongs to the recording.
  std::vector<std::string> inputs = {o.config, o.forces, o.truth};
  for (const std::string& log : o.logs) {
    inputs.push_back(log);
    inputs.push_back(log + ".truth.csv");
  }
  inputs.insert(inputs.end(), o.models.begin(), o.models.end());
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
  if (o.logs.size() > 1) {
    // One capture, one CSV, one truth file belong to one log.
    for (const auto& [given, name] :
         {std::pair{!o.forces.empty(), "--forces"}, std::pair{!o.truth.empty(), "--truth"},
          std::pair{!o.write_forces.empty(), "--write-forces"},
          std::pair{!o.write_csv.empty(), "--write-csv"}}) {
      if (given) {
        std::fprintf(stderr, "eval: %s takes one LOG (%zu given); several logs are scored pooled\n", name,
                     o.logs.size());
        return kExitBadInput;
      }
    }
  }
  for (std::size_t i = 0; i < o.logs.size(); ++i) {
    for (std::size_t k = 0; k < i; ++k) {
      std::error_code ec;
      if (std::filesystem::equivalent(o.logs[i], o.logs[k], ec)) {
        std::fprintf(stderr, "eval: %s and %s are the same log: pooled, it would count twice\n",
                     o.logs[k].c_str(), o.logs[i].c_str());
        return kExitBadInput;
      }
    }
  }
  std::vector<LogInput> logs;
  for (const std::string& path : o.logs) {
    LogInput in;
    in.path = path;
    in.records = drv::readCandumpLog(path);
    // The replay steps the estimators by [loop] control_period_us per cycle: a log recorded at another rate
    // would feed the velocity filter and the UKFs a wrong time step (GP2 alone would not show it).
    const double period_s = static_cast<double>(config.loop.control_period_us) * 1e-6;
    const double log_period_s = pairCycles(in.records, config.protocol).medianCyclePeriod_s();
    if (log_period_s > 0.0 && std::abs(log_period_s - period_s) > kMaxCyclePeriodMismatch * period_s) {
      std::fprintf(
          stderr,
          "eval: %s: its median cycle period is %.4g ms but [loop] control_period_us = %lld (%.4g ms)%s: "
          "the estimators would integrate a wrong time step; eval a log at the configured rate "
          "(gripforce retime) or give a -c whose control_period_us is the log's\n",
          path.c_str(), log_period_s * 1e3, static_cast<long long>(config.loop.control_period_us),
          period_s * 1e3, o.config.empty() ? " (the default)" : (" in " + o.config).c_str());
      return kExitBadInput;
    }
    if (const int rc = readLogTruth(o, config, in); rc != 0) return rc;
    logs.push_back(std::move(in));
  }
  std::string truth_source = logs.front().truth_source;
  if (logs.size() > 1) {
    const bool csv = !logs.front().truth_csv.empty();
    for (const LogInput& in : logs) {
      if (in.truth_csv.empty() != !csv) {
        std::fprintf(stderr,
                     "eval: %s's truth is %s, %s's is %s: pooled logs are scored against one kind of "
                     "truth (--sensor-truth: the force-sensor frames of every log)\n",
                     logs.front().path.c_str(), logs.front().truth_source.c_str(), in.path.c_str(),
                     in.truth_source.c_str());
        return kExitBadInput;
      }
    }
    truth_source =
        csv ? "each log's truth CSV (LOG.truth.csv: noise-free if simulated, a reference sensor if "
              "imported)"
            : fmt::format("each log's force-sensor frames (0x{:X}; measured, with sensor noise)",
                          config.protocol.sensor_id);
  }
  std::fprintf(report, "truth: %s\n", truth_source.c_str());

  // The offline replays: scored themselves, or the reference a capture is aligned to.
  const bool capture = !o.forces.empty();
  if (o.models.empty() && o.estimator != "dynamic_ukf" && !(capture && !o.config.empty()) &&
      !(o.estimator == "auto" && !o.config.empty() &&
        config.estimator.kind == est::EstimatorKind::kDynamicUkf)) {
    bool only_dynamic = o.estimator != "auto";
    if (o.estimator != "auto") {
      for (const std::string& name : splitList(o.estimator))
        only_dynamic = only_dynamic && name == "dynamic_ukf";
    }
    if (!only_dynamic) {
      if (capture) {
        std::fprintf(
            stderr,
            "eval: --forces: give the model gripforced ran (--model MODEL, or -c with its [estimator] "
            "model_path): the capture is placed on LOG's cycles by comparing its forces with the "
            "offline replay's\n");
      } else {
        std::fprintf(stderr, "eval: give --model MODEL (or --forces CAPTURE to score a daemon's output)\n");
      }
      return kExitBadInput;
    }
  }
  std::string error;
  const std::vector<Planned> plan = planEstimators(o, config, error);
  if (plan.empty()) {
    std::fprintf(stderr, "eval: %s\n", error.c_str());
    return kExitBadInput;
  }
  if (plan.size() > 1 && (!o.write_forces.empty() || !o.write_csv.empty())) {
    std::fprintf(stderr,
                 "eval: --write-forces and --write-csv take one estimator; with several, --out DIR writes "
                 "predictions.csv with all of them\n");
    return kExitBadInput;
  }
  if (!o.out.empty()) prepareOutDir(o.out, o.force, false);  // refused before the replays; created after
  std::vector<std::unique_ptr<est::Estimator>> estimators;
  for (const Planned& p : plan) {
    daemon::DaemonConfig c = config;
    c.estimator.kind = p.kind;
    c.estimator.model_path = p.model;
    estimators.push_back(daemon::buildEstimator(c, p.model, error));
    if (!estimators.back()) {
      std::fprintf(stderr, "eval: %s\n", error.c_str());
      return kExitBadInput;
    }
  }
  const double period_us = static_cast<double>(config.loop.control_period_us);
  // Every estimator over every log; the logs are then pooled into one sequence of cycles (each later log
  // shifted to start one period after the previous one's last output) with their truth rows appended.
  std::vector<std::vector<EstimateRow>> offline(plan.size());
  std::vector<CycleInputRow> cycle_inputs;
  std::vector<TruthRow> truth, sensor;
  std::vector<long> placed, sensor_placed;
  std::vector<std::size_t> log_begin;
  std::int64_t shift_us = 0;
  std::int64_t start_us = 0;  // the first log's first frame
  const bool progress = plan.size() > 1 || logs.size() > 1 || !o.out.empty();
  for (std::size_t i = 0; i < logs.size(); ++i) {
    const LogInput& in = logs[i];
    const std::string of = logs.size() > 1 ? fmt::format(" ({}/{})", i + 1, logs.size()) : std::string();
    std::vector<std::vector<EstimateRow>> rows;
    std::vector<CycleInputRow> log_inputs;
    for (std::size_t s = 0; s < plan.size(); ++s) {
      const auto t0 = std::chrono::steady_clock::now();
      if (progress) {
        std::fprintf(stderr, "eval: [%zu/%zu] %s over %s%s ...\n", s + 1, plan.size(),
                     est::toString(plan[s].kind), in.path.c_str(), of.c_str());
      }
      estimators[s]->reset();  // each log from the estimator's initial state
      rows.push_back(replayOffline(in.records, config, estimators[s].get(), s == 0 ? &log_inputs : nullptr));
      if (progress) {
        std::fprintf(stderr, "eval: [%zu/%zu] %s: %zu cycles in %.1f s\n", s + 1, plan.size(),
                     est::toString(plan[s].kind), rows.back().size(),
                     std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      }
      if (const est::SessionOffsetStatus* so = estimators[s]->sessionOffset(); so != nullptr)
        std::fprintf(stderr, "eval: [%zu/%zu] %s: session offset %s\n", s + 1, plan.size(),
                     est::toString(plan[s].kind), est::describe(*so).c_str());
      if (rows.back().empty()) {
        std::fprintf(stderr, "eval: %s has no motor cycles (IDs 0x%X..0x%X): nothing to estimate\n",
                     in.path.c_str(), config.protocol.motor_base_id,
                     config.protocol.motor_base_id + static_cast<std::uint32_t>(drv::kMotorCount) - 1);
        return kExitBadInput;
      }
      // The cycles depend on the frames and their times only: every estimator sees the same ones.
      bool same = rows.back().size() == rows.front().size();
      for (std::size_t k = 0; same && k < rows.back().size(); ++k)
        same = rows.back()[k].sequence == rows.front()[k].sequence;
      if (!same) throw std::runtime_error("the offline replays of the estimators emitted different cycles");
    }
    // Placed on this log's truth and sensor rows, then appended (indices into the pooled rows).
    // Without a truth CSV the truth is these sensor frames, already decoded by readLogTruth.
    const std::vector<TruthRow> log_sensor =
        in.truth_csv.empty() ? in.truth : truthFromSensorFrames(in.records, config.protocol);
    const std::vector<long> p = matchTruth(rows.front(), in.truth, period_us);
    const std::vector<long> q = matchTruth(rows.front(), log_sensor, period_us);
    const auto append = [](std::vector<long>& to, const std::vector<long>& from, std::size_t base) {
      for (const long k : from) to.push_back(k >= 0 ? k + static_cast<long>(base) : -1);
    };
    append(placed, p, truth.size());
    append(sensor_placed, q, sensor.size());
    truth.insert(truth.end(), in.truth.begin(), in.truth.end());
    sensor.insert(sensor.end(), log_sensor.begin(), log_sensor.end());
    if (i > 0) {
      shift_us =
          offline.front().back().time_us + config.loop.control_period_us - rows.front().front().time_us;
    }
    log_begin.push_back(offline.front().size());
    cycle_inputs.insert(cycle_inputs.end(), log_inputs.begin(), log_inputs.end());
    if (i == 0) start_us = in.records.front().frame.time_us;
    std::vector<drv::CandumpRecord>().swap(logs[i].records);  // not needed any more: memory for the next log
    for (std::size_t s = 0; s < plan.size(); ++s) {
      for (EstimateRow& row : rows[s]) row.time_us += shift_us;
      offline[s].insert(offline[s].end(), rows[s].begin(), rows[s].end());
    }
  }
  const auto nothingScored = [&](const Evaluation& e, const char* what) {
    std::fprintf(
        stderr,
        "eval: %s: nothing scored: of %llu outputs %llu matched a truth row (of %llu); of those, jaw "
        "outputs not valid: left %llu, right %llu; valid but without truth (NaN): left %llu, right %llu\n",
        what, static_cast<unsigned long long>(e.outputs), static_cast<unsigned long long>(e.matched),
        static_cast<unsigned long long>(e.truth_rows), static_cast<unsigned long long>(e.jaw[0].invalid),
        static_cast<unsigned long long>(e.jaw[1].invalid), static_cast<unsigned long long>(e.jaw[0].no_truth),
        static_cast<unsigned long long>(e.jaw[1].no_truth));
    return kExitBadInput;
  };

  // The capture (--forces), placed on the offline cycles of its estimator.
  std::vector<EstimateRow> captured;
  std::vector<long> capture_index;  // per captured row: offline cycle, or -1
  std::size_t reference = 0;        // the offline series the capture is aligned to
  std::string alignment;
  if (capture) {
    std::uint64_t unpaired = 0;
    captured = readCapturedForces(drv::readCandumpLog(o.forces), config.protocol, unpaired);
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
    if (plan.size() > 1) {  // the estimator the capture's frames name (byte 6)
      std::size_t found = plan.size();
      for (std::size_t s = 0; s < plan.size(); ++s) {
        for (const EstimateRow& row : captured) {
          if (row.jaw[0].estimator == plan[s].kind) found = s;
          if (row.jaw[0].estimator != est::EstimatorKind::kNone) break;
        }
      }
      if (found == plan.size()) {
        std::fprintf(stderr, "eval: %s: its frames name an estimator not in --estimator %s\n",
                     o.forces.c_str(), o.estimator.c_str());
        return kExitBadInput;
      }
      reference = found;
    }
    const est::EstimatorKind kind = plan[reference].kind;
    const CaptureAlignment a = alignCapture(captured, offline[reference]);
    if (!a.error.empty()) {
      std::fflush(report);  // the capture line above, then why it is refused
      std::fprintf(stderr, "eval: %s not aligned to the offline %s replay of %s: %s\n", o.forces.c_str(),
                   est::toString(kind), o.logs[0].c_str(), a.error.c_str());
      return kExitBadInput;
    }
    std::uint64_t rows_placed = 0;
    for (const long k : a.reference_index) {
      if (k >= 0) ++rows_placed;
    }
    alignment = fmt::format(
        "aligned to the offline {} replay: first placed captured cycle = cycle {} of {} (offset {} cycles); "
        "{} of "
        "{} runs placed, {} of {} rows (runs of < {} valid jaw outputs are left unmatched); {:.1f} % of {} "
        "valid "
        "jaw outputs agree within {:.3f} N (best rejected placement {:.1f} %); capture period {:.0f} us",
        est::toString(kind), a.first_index, o.logs[0], a.first_index, a.placed_segments, a.segments,
        rows_placed, captured.size(), kAlignMinCompared,
        100.0 * static_cast<double>(a.agreeing) / static_cast<double>(a.compared), a.compared,
        kAlignToleranceN, 100.0 * a.runner_up, a.capture_period_us);
    std::fprintf(report, "%s\n", alignment.c_str());
    capture_index = a.reference_index;
    std::vector<long> via(captured.size(), -1);  // capture row -> offline row -> its truth row
    for (std::size_t i = 0; i < captured.size(); ++i) {
      if (capture_index[i] >= 0) via[i] = placed[static_cast<std::size_t>(capture_index[i])];
    }
    const Evaluation e = evaluatePlaced(captured, via, truth);
    if (e.jaw[0].valid + e.jaw[1].valid == 0) return nothingScored(e, o.forces.c_str());  // never zeros
    std::fprintf(report, "%s", formatEvaluation(e).c_str());
    if (!o.write_csv.empty()) writeEstimateCsv(o.write_csv, captured, via, truth);
  } else {
    for (std::size_t s = 0; s < plan.size(); ++s) {
      const Evaluation e = evaluatePlaced(offline[s], placed, truth);
      if (e.jaw[0].valid + e.jaw[1].valid == 0) return nothingScored(e, est::toString(plan[s].kind));
      std::fprintf(report, "offline %s over %s: %zu output cycles\n", est::toString(plan[s].kind),
                   logs.size() > 1 ? fmt::format("{} logs pooled", logs.size()).c_str() : o.logs[0].c_str(),
                   offline[s].size());
      std::fprintf(report, "%s", formatEvaluation(e).c_str());
    }
    if (!o.write_csv.empty()) writeEstimateCsv(o.write_csv, offline.front(), placed, truth);
  }

  if (!o.write_forces.empty()) {
    drv::OutputFile out;  // an old file stays as it was unless the whole log is written
    if (!out.open(o.write_forces)) throw std::runtime_error(out.error());
    for (const EstimateRow& row : capture ? captured : offline.front()) {
      for (const auto& f : row.frames) {
        drv::CanFrame stamped = f;
        stamped.time_us = row.time_us;
        if (!drv::writeCandumpLine(out, stamped, "vcan0")) throw std::runtime_error(out.error());
      }
    }
    if (!out.commit()) throw std::runtime_error(out.error());
  }
  if (o.out.empty()) return 0;

  // The report: every offline series on the offline cycles, and the capture on the cycles it holds.
  ReportCycles cycles;
  const std::vector<EstimateRow>& ref = offline.front();
  cycles.start_us = start_us;
  cycles.log_begin = log_begin;
  cycles.period_s = period_us * 1e-6;
  cycles.zero_force_n = o.zero_force_n;
  cycles.inputs = cycle_inputs;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (std::size_t k = 0; k < ref.size(); ++k) {
    cycles.time_us.push_back(ref[k].time_us);
    cycles.sequence.push_back(ref[k].sequence);
    cycles.truth_n.push_back(placed[k] >= 0 ? truth[static_cast<std::size_t>(placed[k])].force_n
                                            : std::array<double, drv::kJawCount>{nan, nan});
    cycles.truth_noise_sd_n.push_back(placed[k] >= 0 ? truth[static_cast<std::size_t>(placed[k])].noise_sd_n
                                                     : std::array<double, drv::kJawCount>{0.0, 0.0});
    cycles.sensor_n.push_back(sensor_placed[k] >= 0
                                  ? sensor[static_cast<std::size_t>(sensor_placed[k])].force_n
                                  : std::array<double, drv::kJawCount>{nan, nan});
  }
  std::vector<ReportSeries> series;
  for (std::size_t s = 0; s < plan.size(); ++s) {
    ReportSeries S;
    S.label = est::toString(plan[s].kind);
    S.source = "offline";
    S.kind = plan[s].kind;
    S.model_path = est::gpModelKind(plan[s].kind) == est::EstimatorKind::kNone ? "" : plan[s].model;
    S.model_sha256 = digest(S.model_path);
    S.rows = std::move(offline[s]);
    S.present.assign(S.rows.size(), true);
    series.push_back(std::move(S));
  }
  ReportContext ctx;
  if (capture) {
    ReportSeries S;
    S.kind = plan[reference].kind;
    S.label = std::string(est::toString(S.kind)) + "_capture";
    S.source = "capture " + o.forces;
    S.model_path = series[reference].model_path;
    S.model_sha256 = series[reference].model_sha256;
    S.rows.resize(cycles.time_us.size());
    S.present.assign(cycles.time_us.size(), false);
    for (std::size_t i = 0; i < captured.size(); ++i) {
      if (capture_index[i] < 0) continue;
      S.rows[static_cast<std::size_t>(capture_index[i])] = captured[i];
      S.present[static_cast<std::size_t>(capture_index[i])] = true;
    }
    series.push_back(std::move(S));
    ctx.capture_path = o.forces;
    ctx.capture_sha256 = digest(o.forces);
    ctx.alignment = alignment;
  }
  ctx.command = invokedCommandLine();
  for (std::size_t i = 0; i < logs.size(); ++i) {
    const std::size_t end = i + 1 < log_begin.size() ? log_begin[i + 1] : cycles.time_us.size();
    ctx.logs.push_back({logs[i].path, digest(logs[i].path), end - log_begin[i]});
  }
  ctx.truth_source = truth_source;
  ctx.figures = !o.no_figures;
  const Report r = buildReport(cycles, series);
  prepareOutDir(o.out, o.force, true);
  std::string figures_error;
  std::fprintf(stderr, "eval: writing the report%s into %s ...\n",
               o.no_figures ? "" : " and drawing its figures", o.out.c_str());
  writeReport(o.out, ctx, cycles, series, r, figures_error);
  if (!figures_error.empty() && !o.no_figures)
    std::fprintf(stderr, "eval: figures not drawn: %s\n", figures_error.c_str());
  std::fprintf(report, "report: %s/report.md (summary.json, predictions.csv, figures/)\n", o.out.c_str());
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
  cmd->add_option("log", o->logs,
                  "Input recording (candump -l log with motor and force-sensor frames); several are scored "
                  "pooled: every table over all their cycles together")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("-m,--model", o->models,
                  "Frozen model (gripforce train); repeat for several estimators: each GP estimator runs on "
                  "the model of its kind (gp2, gp2ukf: the GP2 model; gp3, gp3ukf: the GP3 model)")
      ->check(CLI::ExistingFile);
  cmd->add_option("-c,--config", o->config, "gripforced.toml for the protocol map and estimator settings")
      ->check(CLI::ExistingFile);
  cmd->add_option("--estimator", o->estimator,
                  "auto (one per model, of its kind), or a comma-separated list of gp2, gp3, gp2ukf, gp3ukf, "
                  "dynamic_ukf (no model: the [dynamic_ukf] parameters)")
      ->capture_default_str();
  cmd->add_option(
      "--out", o->out,
      "Write the evaluation report into this directory (created; refused if not empty unless "
      "--force): report.md, summary.json, predictions.csv, chi2_hist.csv, figures/*.png (gnuplot)");
  cmd->add_option(
         "--zero-force-n", o->zero_force_n,
         "With --out: Table I scores the runs of at least 0.2 s where |truth| <= this [N] (a measured "
         "truth needs a value above the sensor's noise)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--no-figures", o->no_figures,
                "With --out: the tables, predictions.csv and the gnuplot script, but no PNGs (faster on "
                "long runs; gnuplot figures/figures.gp in DIR draws them later)");
  cmd->add_flag("--force", o->force,
                "With --out: replace the report's files in a directory that is not empty");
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
  cmd->callback([o] { runOrExit("eval", [&] { return runEval(*o); }); });
}

}  // namespace gripforce::cli
