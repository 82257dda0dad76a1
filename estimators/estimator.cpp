// SPDX-License-Identifier: MIT
#include "estimators/estimator.hpp"

namespace gripforce::est {

const char* toString(EstimatorKind kind) {
  switch (kind) {
    case EstimatorKind::kNone:
      return "none";
    case EstimatorKind::kGp2:
      return "gp2";
    case EstimatorKind::kGp3:
      return "gp3";
    case EstimatorKind::kGp2Ukf:
      return "gp2ukf";
    case EstimatorKind::kGp3Ukf:
      return "gp3ukf";
    case EstimatorKind::kDynamicUkf:
      return "dynamic_ukf";
  }
  return "?";
}

std::optional<EstimatorKind> estimatorKindFromString(std::string_view name) {
  for (const EstimatorKind k : kEstimatorKinds) {
    if (name == toString(k)) return k;
  }
  return std::nullopt;
}

EstimatorKind gpModelKind(EstimatorKind kind) {
  switch (kind) {
    case EstimatorKind::kGp2:
    case EstimatorKind::kGp2Ukf:
      return EstimatorKind::kGp2;
    case EstimatorKind::kGp3:
    case EstimatorKind::kGp3Ukf:
      return EstimatorKind::kGp3;
    case EstimatorKind::kNone:
    case EstimatorKind::kDynamicUkf:
      break;
  }
  return EstimatorKind::kNone;
}

}  // namespace gripforce::est
