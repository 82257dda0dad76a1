// SPDX-License-Identifier: MIT
#include "estimators/gp_ukf.hpp"

#include <algorithm>
#include <cmath>

namespace gripforce::est {

namespace {
bool positiveFinite(double v) { return std::isfinite(v) && v > 0.0; }
}  // namespace

std::string validateGpUkfConfig(const GpUkfConfig& c) {
  for (std::size_t k = 0; k < kGpMaxDims; ++k) {
    if (!positiveFinite(c.input_sd[k])) return "input_sd[" + std::to_string(k) + "] must be > 0";
  }
  if (!positiveFinite(c.force_rw_n_per_sqrt_s)) return "force_rw_n_per_sqrt_s must be > 0";
  if (!positiveFinite(c.max_dt_s)) return "max_dt_s must be > 0";
  // n + λ = α²(n + κ) grows with n, so D = 2 (the fewest GP inputs) and kGpMaxDims bound every model.
  UnscentedScalarWeights w;
  if (!w.compute(static_cast<int>(kGpMaxDims), c.unscented) || !w.compute(2, c.unscented)) {
    return "unscented: alpha, kappa give n + lambda <= 0";
  }
  return {};
}

bool GpUkf::load(const GpModel& model, GpVarianceMode mode, const GpUkfConfig& config, std::string& error) {
  loaded_ = false;
  if (std::string m = validateGpUkfConfig(config); !m.empty()) {
    error = "GP-UKF config: " + m;
    return false;
  }
  const EstimatorKind k = model.features.kind;
  if (k != EstimatorKind::kGp2 && k != EstimatorKind::kGp3) {
    error = "GP-UKF needs a GP2 or GP3 model";
    return false;
  }
  for (std::size_t j = 0; j < kJaws; ++j) {
    if (model.jaws[j].dims != model.features.dims()) {
      error = "GP-UKF: jaw " + std::to_string(j) + " input dimension does not match the feature config";
      return false;
    }
    if (!jaws_[j].predictor.load(model.jaws[j], mode, error)) return false;
  }
  dims_ = model.features.dims();
  if (dims_ < 1 || dims_ > kGpMaxDims || !weights_.compute(static_cast<int>(dims_), config.unscented)) {
    error = "GP-UKF: no valid sigma points for this input dimension";
    return false;
  }
  config_ = config;
  // Each input's σ by what it is (the model's input layout).
  const GpInputLayout layout = model.features.layout();
  input_sd_ = {};
  for (std::size_t d = 0; d < dims_; ++d) {
    switch (layout.input[d]) {
      case GpInput::kPosition:
      case GpInput::kRestPlay:  // the play is 1-Lipschitz in q_m: the position's σ
        input_sd_[d] = config.input_sd[0];
        break;
      case GpInput::kTorque:
      case GpInput::kRestTorque:  // the travel torque averages Γ: the torque's σ
        input_sd_[d] = config.input_sd[1];
        break;
      case GpInput::kVelocity:
        input_sd_[d] = config.input_sd[2];
        break;
      case GpInput::kWrist:
        input_sd_[d] = config.input_sd[3];
        break;
    }
  }
  builder_ = GpFeatureBuilder(model.features);
  kind_ = k == EstimatorKind::kGp2 ? EstimatorKind::kGp2Ukf : EstimatorKind::kGp3Ukf;
  loaded_ = true;
  reset();
  return true;
}

void GpUkf::reset() {
  builder_.reset();
  for (Jaw& jaw : jaws_) {
    jaw.initialised = false;
    jaw.force_n = 0.0;
    jaw.p_n2 = 0.0;
  }
}

void GpUkf::step(const CycleInput& in, CycleOutput& out) noexcept {
  if (!loaded_) {
    for (JawEstimate& e : out) e = JawEstimate{0.0, -1.0, est_flags::kDegraded};
    return;
  }
  std::array<GpVector, kJaws> x{};
  builder_.build(in, x);
  const bool dt_ok = std::isfinite(in.dt_s) && in.dt_s > 0.0;
  for (std::size_t j = 0; j < kJaws; ++j) {
    Jaw& jaw = jaws_[j];
    bool finite = dt_ok;
    for (std::size_t k = 0; k < dims_; ++k) finite = finite && std::isfinite(x[j][k]);
    if (!finite) {
      out[j] = JawEstimate{jaw.force_n, -1.0, est_flags::kDegraded};
      continue;
    }
    // Centre point: the full prediction (mean, latent σ, OOD) of GP2/GP3.
    GpPrediction c;
    jaw.predictor.predict(x[j], c);
    // Sigma points of N(x, diag(σ_u²)): χ±ₖ = x ± γ σ_k e_k (the columns of the diagonal factor) [WM00 eq.
    // 15].
    double sum = 0.0;
    std::array<double, 2 * kGpMaxDims> mu{};
    for (std::size_t k = 0; k < dims_; ++k) {
      GpVector xp = x[j];
      GpVector xm = x[j];
      xp[k] += weights_.gamma * input_sd_[k];
      xm[k] -= weights_.gamma * input_sd_[k];
      mu[2 * k] = jaw.predictor.predictMean(xp);
      mu[2 * k + 1] = jaw.predictor.predictMean(xm);
      sum += mu[2 * k] + mu[2 * k + 1];
    }
    const double y = weights_.mean0 * c.mean_n + weights_.other * sum;
    double var_ut = weights_.covariance0 * (c.mean_n - y) * (c.mean_n - y);
    for (std::size_t i = 0; i < 2 * dims_; ++i) var_ut += weights_.other * (mu[i] - y) * (mu[i] - y);
    const double r = std::max(0.0, var_ut) + c.latent_sd_n * c.latent_sd_n + 1e-12;  // R = var_ut + var_gp
    jaw.y_n = y;
    jaw.r_n2 = r;
    if (!jaw.initialised || in.dt_s > config_.max_dt_s) {
      jaw.force_n = y;
      jaw.p_n2 = r;
      jaw.initialised = true;
    } else {
      // Random-walk force state (Algorithm 1: P_q = P + Q), then the scalar Kalman update with (y, R).
      const double q = config_.force_rw_n_per_sqrt_s;
      const double p_pred = jaw.p_n2 + q * q * in.dt_s;
      const double gain = p_pred / (p_pred + r);
      jaw.force_n += gain * (y - jaw.force_n);
      jaw.p_n2 = (1.0 - gain) * p_pred;
    }
    std::uint8_t flags = est_flags::kValid;
    if (c.out_of_distribution) flags |= est_flags::kOutOfDistribution;
    // σ of the true force: P (what is left of y's cycle-to-cycle error after smoothing), the GP's σ of the
    // true force (its persistent model error, which smoothing does not remove) and the lag f − y.
    const double lag_n = jaw.force_n - y;
    const double sd = std::sqrt(jaw.p_n2 + c.sigma_n * c.sigma_n + lag_n * lag_n);
    out[j] = JawEstimate{jaw.force_n, sd, flags};
  }
}

JawFlags GpUkf::skip(double dt_s) noexcept {
  builder_.skip(dt_s);
  for (std::size_t j = 0; j < kJaws; ++j) {
    Jaw& jaw = jaws_[j];
    if (!loaded_ || !jaw.initialised || !std::isfinite(dt_s) || dt_s <= 0.0 || dt_s > config_.max_dt_s) {
      jaw.initialised = false;  // too long a gap: restart the force state at the next measurement
      continue;
    }
    const double q = config_.force_rw_n_per_sqrt_s;
    jaw.p_n2 += q * q * dt_s;
  }
  return {};
}

}  // namespace gripforce::est
