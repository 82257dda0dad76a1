// SPDX-License-Identifier: MIT
#include "daemon/estimator_factory.hpp"

#include "drivers/model_file.hpp"
#include "estimators/dynamic_ukf.hpp"
#include "estimators/gp_estimator.hpp"
#include "estimators/gp_ukf.hpp"

namespace gripforce::daemon {

namespace {

bool loadGpModel(const DaemonConfig& config, const std::string& path, est::GpModel& model,
                 std::string& error) {
  if (!drv::readModelFile(path, model, error)) return false;
  // GP2UKF runs on a GP2 model, GP3UKF on a GP3 model.
  const bool want_gp3 =
      config.estimator.kind == EstimatorChoice::kGp3 || config.estimator.kind == EstimatorChoice::kGp3Ukf;
  const bool is_gp3 = model.features.kind == est::EstimatorKind::kGp3;
  if (want_gp3 != is_gp3) {
    error = path + ": the model is " + (is_gp3 ? "gp3" : "gp2") + " but [estimator] kind = \"" +
            toString(config.estimator.kind) + "\" needs a " + (want_gp3 ? "gp3" : "gp2") + " model";
    return false;
  }
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    if (model.features.jaw_motor[j] != config.protocol.jaw_motor[j]) {
      error = path + ": the model was trained with jaw " + std::to_string(j) + " on motor " +
              std::to_string(model.features.jaw_motor[j]) + " but [protocol] maps it to motor " +
              std::to_string(config.protocol.jaw_motor[j]);
      return false;
    }
  }
  return true;
}

est::GpVarianceMode varianceMode(const DaemonConfig& config) {
  return config.estimator.float32_variance ? est::GpVarianceMode::kFloat32 : est::GpVarianceMode::kExact;
}

}  // namespace

std::unique_ptr<est::Estimator> buildEstimator(const DaemonConfig& config, const std::string& model_path,
                                               std::string& error) {
  if (config.estimator.kind == EstimatorChoice::kDynamicUkf) {
    // Physical parameters from [dynamic_ukf]; no model file.
    if (const std::string why = est::validate(config.dynamic_ukf); !why.empty()) {
      error = "[dynamic_ukf] " + why;
      return nullptr;
    }
    return std::make_unique<est::DynamicUkf>(config.dynamic_ukf);
  }
  est::GpModel model;
  if (!loadGpModel(config, model_path, model, error)) return nullptr;
  if (config.estimator.kind == EstimatorChoice::kGp2Ukf ||
      config.estimator.kind == EstimatorChoice::kGp3Ukf) {
    auto ukf = std::make_unique<est::GpUkf>();
    if (!ukf->load(model, varianceMode(config), config.gp_ukf, error)) {
      error = model_path + ": " + error;
      return nullptr;
    }
    return ukf;
  }
  auto gp = std::make_unique<est::GpEstimator>();
  if (!gp->load(model, varianceMode(config), error)) {
    error = model_path + ": " + error;
    return nullptr;
  }
  return gp;
}

}  // namespace gripforce::daemon
