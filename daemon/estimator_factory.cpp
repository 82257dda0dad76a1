// SPDX-License-Identifier: MIT
#include "daemon/estimator_factory.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>

#include "estimators/gp_estimator.hpp"
#include "estimators/gp_model_format.hpp"

namespace gripforce::daemon {

bool readFileBytes(const std::string& path, std::size_t max_bytes, std::string& bytes, std::string& error) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) {
    error = path + ": " + std::strerror(errno);
    return false;
  }
  bytes.clear();
  char buf[65536];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof(buf), f)) > 0) {
    if (bytes.size() + n > max_bytes) {
      std::fclose(f);
      error = path + ": larger than the largest valid file (" + std::to_string(max_bytes) + " bytes)";
      return false;
    }
    bytes.append(buf, n);
  }
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) {
    error = path + ": read error";
    return false;
  }
  return true;
}

namespace {

est::EstimatorKind kindOf(EstimatorChoice c) {
  switch (c) {
    case EstimatorChoice::kGp2:
      return est::EstimatorKind::kGp2;
    case EstimatorChoice::kGp3:
      return est::EstimatorKind::kGp3;
    case EstimatorChoice::kGp2Ukf:
      return est::EstimatorKind::kGp2Ukf;
    case EstimatorChoice::kGp3Ukf:
      return est::EstimatorKind::kGp3Ukf;
    case EstimatorChoice::kDynamicUkf:
      return est::EstimatorKind::kDynamicUkf;
  }
  return est::EstimatorKind::kGp2;
}

std::unique_ptr<est::Estimator> buildGp(const DaemonConfig& config, const std::string& path,
                                        std::string& error) {
  std::string bytes;
  if (!readFileBytes(path, est::kGpModelMaxBytes, bytes, error)) return nullptr;
  est::GpModel model;
  if (!est::parseGpModel(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size(), model, error)) {
    error = path + ": " + error;
    return nullptr;
  }
  const est::EstimatorKind want = kindOf(config.estimator.kind);
  if (model.features.kind != want) {
    error = path + ": the model is " + (model.features.kind == est::EstimatorKind::kGp3 ? "gp3" : "gp2") +
            " but [estimator] kind = \"" + toString(config.estimator.kind) + "\"";
    return nullptr;
  }
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    if (model.features.jaw_motor[j] != config.protocol.jaw_motor[j]) {
      error = path + ": the model was trained with jaw " + std::to_string(j) + " on motor " +
              std::to_string(model.features.jaw_motor[j]) + " but [protocol] maps it to motor " +
              std::to_string(config.protocol.jaw_motor[j]);
      return nullptr;
    }
  }
  auto gp = std::make_unique<est::GpEstimator>();
  const auto mode =
      config.estimator.float32_variance ? est::GpVarianceMode::kFloat32 : est::GpVarianceMode::kExact;
  if (!gp->load(model, mode, error)) {
    error = path + ": " + error;
    return nullptr;
  }
  return gp;
}

}  // namespace

std::unique_ptr<est::Estimator> buildEstimator(const DaemonConfig& config, const std::string& model_path,
                                               std::string& error) {
  switch (config.estimator.kind) {
    case EstimatorChoice::kGp2:
    case EstimatorChoice::kGp3:
      return buildGp(config, model_path, error);
    case EstimatorChoice::kGp2Ukf:
    case EstimatorChoice::kGp3Ukf:
    case EstimatorChoice::kDynamicUkf:
      error = std::string("[estimator] kind = \"") + toString(config.estimator.kind) +
              "\" is not available in this build of gripforced yet (gp2 and gp3 are)";
      return nullptr;
  }
  return nullptr;
}

}  // namespace gripforce::daemon
