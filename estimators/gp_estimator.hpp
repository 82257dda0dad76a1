// SPDX-License-Identifier: MIT
#pragma once
// GP2 / GP3 as a run-time est::Estimator: the shared feature builder, then one GpJawPredictor per jaw.
// load() allocates (storage sized to the model within kGpMaxPoints); step() and skip() never do.
#include <string>

#include "estimators/estimator.hpp"
#include "estimators/gp_features.hpp"
#include "estimators/gp_model.hpp"
#include "estimators/gp_predictor.hpp"

namespace gripforce::est {

class GpEstimator final : public Estimator {
 public:
  /// Prepares both jaws of a validated model. Returns false with a message on an inconsistent model.
  [[nodiscard]] bool load(const GpModel& model, GpVarianceMode mode, std::string& error);

  [[nodiscard]] bool loaded() const { return jaws_[0].loaded() && jaws_[1].loaded(); }
  [[nodiscard]] EstimatorKind kind() const override { return builder_.config().kind; }
  [[nodiscard]] const GpJawPredictor& jaw(std::size_t j) const { return jaws_[j]; }
  void reset() override;
  void step(const CycleInput& in, CycleOutput& out) noexcept override;
  /// A stateless regression: the last estimate is held (GP3's velocity filters wait for the next sample).
  [[nodiscard]] JawFlags skip(double dt_s) noexcept override;

 private:
  GpFeatureBuilder builder_{};
  std::array<GpJawPredictor, kJaws> jaws_{};
};

}  // namespace gripforce::est
