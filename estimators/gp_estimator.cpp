// SPDX-License-Identifier: MIT
#include "estimators/gp_estimator.hpp"

namespace gripforce::est {

bool GpEstimator::load(const GpModel& model, GpVarianceMode mode, std::string& error) {
  const EstimatorKind k = model.features.kind;
  if (k != EstimatorKind::kGp2 && k != EstimatorKind::kGp3) {
    error = "model kind is neither GP2 nor GP3";
    return false;
  }
  for (std::size_t j = 0; j < kJaws; ++j) {
    if (model.jaws[j].dims != model.features.dims()) {
      error = "jaw model dimension does not match the feature configuration";
      return false;
    }
    if (!jaws_[j].load(model.jaws[j], mode, error)) {
      error = (j == 0 ? "left jaw: " : "right jaw: ") + error;
      return false;
    }
  }
  builder_ = GpFeatureBuilder(model.features);
  reset();
  return true;
}

void GpEstimator::reset() { builder_.reset(); }

void GpEstimator::step(const CycleInput& in, CycleOutput& out) noexcept {
  std::array<GpVector, kJaws> x;
  builder_.build(in, x);
  for (std::size_t j = 0; j < kJaws; ++j) {
    GpPrediction p;
    jaws_[j].predict(x[j], p);
    JawEstimate& e = out[j];
    e.force_n = p.mean_n;
    e.sigma_n = p.sigma_n;
    e.flags = est_flags::kValid;
    if (p.out_of_distribution) e.flags |= est_flags::kOutOfDistribution;
  }
}

JawFlags GpEstimator::skip(double dt_s) noexcept {
  builder_.skip(dt_s);  // GP3's velocity filters predict over the lost cycle
  return {};
}

}  // namespace gripforce::est
