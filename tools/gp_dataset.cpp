// SPDX-License-Identifier: MIT
#include "tools/gp_dataset.hpp"

#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <utility>

#include "estimators/gp_features.hpp"
#include "estimators/gp_train.hpp"

namespace gripforce::cli {

GpDataset buildGpDataset(const Recording& rec, const est::GpFeatureConfig& features, std::size_t decimate,
                         std::uint32_t source_index) {
  if (decimate < 1) throw std::invalid_argument("decimation must be at least 1");
  GpDataset ds;
  ds.dims = features.dims();
  est::GpFeatureBuilder builder(features);
  std::int64_t last_us = -1;
  for (const RecordedCycle& c : rec.cycles) {
    if (!c.usable()) {
      ++ds.cycles_skipped;
      continue;
    }
    const double dt_s = last_us < 0 ? features.velocity.sample_period_s : (c.time_us - last_us) * 1e-6;
    last_us = c.time_us;
    std::array<est::GpVector, est::kJaws> x;
    builder.build(c.input(dt_s), x);
    ++ds.cycles_used;
    if (!c.has_force || !builder.restWarm()) continue;  // a rest input's start guess is not a training input
    if (ds.labelled++ % decimate != 0) continue;
    for (std::size_t j = 0; j < est::kJaws; ++j) {
      for (std::size_t k = 0; k < ds.dims; ++k) ds.inputs[j].push_back(x[j][k]);
      ds.targets[j].push_back(c.measured_force_n[j]);
    }
    ds.source.push_back(source_index);
  }
  return ds;
}

void appendGpDataset(GpDataset& pooled, const GpDataset& part) {
  if (pooled.dims == 0) pooled.dims = part.dims;
  if (part.dims != pooled.dims)
    throw std::invalid_argument("cannot pool GP training sets of " + std::to_string(pooled.dims) + " and " +
                                std::to_string(part.dims) + " inputs");
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    pooled.inputs[j].insert(pooled.inputs[j].end(), part.inputs[j].begin(), part.inputs[j].end());
    pooled.targets[j].insert(pooled.targets[j].end(), part.targets[j].begin(), part.targets[j].end());
  }
  pooled.source.insert(pooled.source.end(), part.source.begin(), part.source.end());
  pooled.cycles_used += part.cycles_used;
  pooled.cycles_skipped += part.cycles_skipped;
  pooled.labelled += part.labelled;
}

GpDataset buildGpDataset(std::span<const Recording> recs, const est::GpFeatureConfig& features,
                         std::size_t decimate) {
  GpDataset pooled;
  pooled.dims = features.dims();
  for (std::size_t i = 0; i < recs.size(); ++i)
    appendGpDataset(pooled, buildGpDataset(recs[i], features, decimate, static_cast<std::uint32_t>(i)));
  return pooled;
}

std::array<double, est::kJaws> fitCouplingFromRecordings(std::span<const Recording> recs,
                                                         const est::GpFeatureConfig& features) {
  std::array<double, est::kJaws> c{};
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    std::vector<double> jaw, wrist;
    for (const Recording& rec : recs) {
      for (const RecordedCycle& cy : rec.cycles) {
        if (!cy.usable()) continue;
        jaw.push_back(cy.position_rad[features.instrument.jaw_motor[j] % est::kMotors]);
        wrist.push_back(cy.position_rad[features.instrument.wrist_motor % est::kMotors]);
      }
    }
    c[j] = est::fitCoupling(jaw, wrist);
  }
  return c;
}

std::string protocolMismatchHint(const Recording& rec, const drv::ProtocolConfig& protocol) {
  if (rec.unknown_ids.empty()) return "";
  std::string ids;
  for (const std::uint32_t id : rec.unknown_ids) {
    char hex[16];
    std::snprintf(hex, sizeof hex, "%s0x%X", ids.empty() ? "" : ", ", id);
    ids += hex;
  }
  char expected[160];
  std::snprintf(
      expected, sizeof expected,
      "the protocol map expects motor frames 0x%X..0x%X and force-sensor frames 0x%X", protocol.motor_base_id,
      protocol.motor_base_id + static_cast<std::uint32_t>(drv::kMotorCount) - 1, protocol.sensor_id);
  return "; " + std::to_string(rec.frames) + " frames read, " + std::to_string(rec.rejected_frames) +
         " of them with IDs outside the protocol map (" + ids + (rec.more_unknown_ids ? ", ..." : "") +
         "); " + expected +
         ": if this log uses another map, give it with -c CONFIG ([protocol], docs/protocol.md)";
}

TrainingLogs loadTrainingLogs(const std::vector<std::string>& paths, const drv::ProtocolConfig& protocol) {
  if (paths.empty()) throw std::runtime_error("no training log given");
  TrainingLogs logs;
  logs.recordings.reserve(paths.size());
  for (const std::string& path : paths) {
    Recording rec = loadRecording(path, protocol);  // throws "path: ..." / "path:line: ..."
    const double period_s = rec.medianCyclePeriod_s();
    if (rec.cyclesWithForce() < 2 || !(period_s > 0.0))
      throw std::runtime_error(path + ": " + std::to_string(rec.cyclesWithForce()) +
                               " complete cycles with a force-sensor frame (paired by sequence number); "
                               "training needs at least 2 per log" +
                               protocolMismatchHint(rec, protocol));
    if (logs.recordings.empty()) {
      logs.period_s = period_s;
    } else if (std::abs(period_s - logs.period_s) > kMaxCyclePeriodMismatch * logs.period_s) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    ": median cycle period %.4f ms differs from the first log's %.4f ms by more than %.0f %% "
                    "(one model has one velocity-filter rate; gripforce retime can re-stamp a log)",
                    period_s * 1e3, logs.period_s * 1e3, kMaxCyclePeriodMismatch * 100.0);
      throw std::runtime_error(path + buf);
    }
    logs.recordings.push_back(std::move(rec));
  }
  return logs;
}

}  // namespace gripforce::cli
