// SPDX-License-Identifier: MIT
#include "tools/gp_dataset.hpp"

#include <stdexcept>

#include "estimators/gp_features.hpp"
#include "estimators/gp_train.hpp"

namespace gripforce::cli {

GpDataset buildGpDataset(const Recording& rec, const est::GpFeatureConfig& features, std::size_t decimate) {
  if (decimate < 1) throw std::invalid_argument("decimation must be at least 1");
  GpDataset ds;
  ds.dims = features.dims();
  est::GpFeatureBuilder builder(features);
  std::int64_t last_us = -1;
  for (const RecordedCycle& c : rec.cycles) {
    if (!c.complete()) {
      ++ds.cycles_skipped;
      continue;
    }
    const double dt_s = last_us < 0 ? features.velocity.sample_period_s : (c.time_us - last_us) * 1e-6;
    last_us = c.time_us;
    std::array<est::GpVector, est::kJaws> x;
    builder.build(c.input(dt_s), x);
    ++ds.cycles_used;
    if (!c.has_force) continue;
    if (ds.labelled++ % decimate != 0) continue;
    for (std::size_t j = 0; j < est::kJaws; ++j) {
      for (std::size_t k = 0; k < ds.dims; ++k) ds.inputs[j].push_back(x[j][k]);
      ds.targets[j].push_back(c.measured_force_n[j]);
    }
  }
  return ds;
}

std::array<double, est::kJaws> fitCouplingFromRecording(const Recording& rec,
                                                        const est::GpFeatureConfig& features) {
  std::array<double, est::kJaws> c{};
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    std::vector<double> jaw, wrist;
    for (const RecordedCycle& cy : rec.cycles) {
      if (!cy.complete()) continue;
      jaw.push_back(cy.position_rad[features.jaw_motor[j] % est::kMotors]);
      wrist.push_back(cy.position_rad[features.wrist_motor % est::kMotors]);
    }
    c[j] = est::fitCoupling(jaw, wrist);
  }
  return c;
}

}  // namespace gripforce::cli
