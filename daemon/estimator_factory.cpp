// SPDX-License-Identifier: MIT
#include "daemon/estimator_factory.hpp"

#include "daemon/cycle_engine.hpp"
#include "drivers/model_file.hpp"
#include "estimators/dynamic_ukf.hpp"
#include "estimators/gp_estimator.hpp"
#include "estimators/gp_ukf.hpp"
#include "estimators/session_offset.hpp"

namespace gripforce::daemon {

namespace {

bool loadGpModel(const DaemonConfig& config, const std::string& path, est::GpModel& model,
                 std::string& error) {
  if (!drv::readModelFile(path, model, error)) return false;
  // GP2UKF runs on a GP2 model, GP3UKF on a GP3 model.
  const est::EstimatorKind wanted = est::gpModelKind(config.estimator.kind);
  if (model.features.kind != wanted) {
    error = path + ": the model is " + est::toString(model.features.kind) + " but [estimator] kind = \"" +
            est::toString(config.estimator.kind) + "\" needs a " + est::toString(wanted) + " model";
    return false;
  }
  // The model's inputs are the motors it was trained on: the one instrument map must be the same.
  const est::InstrumentMap& trained = model.features.instrument;
  const est::InstrumentMap& wired = config.protocol.instrument;
  if (trained != wired) {
    error = path + ": the model was trained with jaw motors " + std::to_string(trained.jaw_motor[0]) + ", " +
            std::to_string(trained.jaw_motor[1]) + " and wrist motor " + std::to_string(trained.wrist_motor) +
            " but [protocol] maps jaw_left_motor = " + std::to_string(wired.jaw_motor[0]) +
            ", jaw_right_motor = " + std::to_string(wired.jaw_motor[1]) +
            ", wrist_motor = " + std::to_string(wired.wrist_motor);
    return false;
  }
  return true;
}

est::GpVarianceMode varianceMode(const DaemonConfig& config) { return config.estimator.variance_mode; }

}  // namespace

namespace {

std::unique_ptr<est::Estimator> buildBareEstimator(const DaemonConfig& config, const std::string& model_path,
                                                   std::string& error) {
  if (config.estimator.kind == est::EstimatorKind::kDynamicUkf) {
    // Physical parameters from [dynamic_ukf]; no model file.
    if (const std::string why = est::validateDynamicUkfConfig(config.dynamic_ukf); !why.empty()) {
      error = "[dynamic_ukf] " + why;
      return nullptr;
    }
    return std::make_unique<est::DynamicUkf>(config.dynamic_ukf, config.protocol.instrument);
  }
  est::GpModel model;
  if (!loadGpModel(config, model_path, model, error)) return nullptr;
  if (config.estimator.kind == est::EstimatorKind::kGp2Ukf ||
      config.estimator.kind == est::EstimatorKind::kGp3Ukf) {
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

}  // namespace

std::unique_ptr<est::Estimator> buildEstimator(const DaemonConfig& config, const std::string& model_path,
                                               std::string& error) {
  std::unique_ptr<est::Estimator> e = buildBareEstimator(config, model_path, error);
  if (e == nullptr || config.session_offset.mode == est::SessionOffsetMode::kOff) return e;
  // The session-offset correction sits in front of every estimator alike (estimators/session_offset.hpp).
  return std::make_unique<est::SessionOffsetEstimator>(
      std::move(e), config.session_offset, config.protocol.instrument, rt::cycleTiming(config.loop).period_s);
}

}  // namespace gripforce::daemon
