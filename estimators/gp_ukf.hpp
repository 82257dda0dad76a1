// SPDX-License-Identifier: MIT
#pragma once
// GP2UKF / GP3UKF: the GP-based UKF of Li & Hannaford (RA-L 2017, Algorithm 1) on the frozen GP2/GP3 model.
//
// Algorithm 1 draws sigma points of "X_s", passes them through the trained GP and recovers a mean and a
// covariance (eqs. 3-4 and the two sums after them), but leaves open what X_s is. The choice made here:
//   1. X_s is the GP input u (q_m, Γ[, q̇_m]) as a predictor of the force: u ~ N(u_meas, Σ_u),
//      Σ_u = diag(σ_u²) from the encoder quantum, and for the torque the motor's Coulomb friction band,
//      whose sign the GP cannot see (GpUkfConfig::input_sd gives the derivation).
//   2. Unscented transform of that Gaussian through the frozen GP mean μ(·) (GpJawPredictor::predictMean,
//      O(N·D) per point, on the predictor's own copy of the model): 2D + 1 sigma points,
//      y = Σ Wᵐ μ(χᵢ), var_ut = Σ Wᶜ (μ(χᵢ) − y)²: the GP mean averaged over what the input leaves open
//      (Girard et al. 2003's uncertain-input prediction, by sigma points instead of in closed form).
//   3. The GP's own latent variance at the measured input, var_gp, is added: R = var_ut + var_gp is the
//      variance of y as a pseudo-measurement (its cycle-to-cycle part: the GP's model error, which persists
//      for seconds, is not averaged away by filtering and stays out of R).
//   4. A random-walk force state f (Algorithm 1's "P_q = P_{t−1} + Q_t"): P⁻ = P + q² dt, then the scalar
//      Kalman update with (y, R).
// What follows is the seed's qualitative finding (RA-L 2017 §IV; tests/gp_ukf_test.cpp): the output is much
// smoother than GP2's, with no visible delay. At the force peaks, where the learned map bends over at the
// top of the training data, the average in 2 lies below μ(u_meas) (Jensen's inequality for a concave
// function), so the peaks are under-estimated: "conservative", with the largest errors at the peaks.
// The σ reported is that of the true force, as for GP2, but not P: the Kalman update assumes independent
// pseudo-measurement errors, while the GP's errors persist for seconds (the same input region, the same
// bias), so P shrinks far below the real error (GP3UKF covered 50 % at ±3σ that way). Reported:
// σ² = P + σ_gp² + (f − y)²: P for what smoothing leaves of y's cycle-to-cycle error, σ_gp² (the GP's
// calibrated σ of the true force) for its persistent model error, which smoothing cannot remove, and the
// squared distance the smoothing moved the estimate from y (its lag).
//
// load() allocates (model-sized storage); step() and skip() never do.
#include <array>
#include <cstdint>
#include <string>

#include "estimators/estimator.hpp"
#include "estimators/gp_features.hpp"
#include "estimators/gp_model.hpp"
#include "estimators/gp_predictor.hpp"
#include "estimators/ukf.hpp"

namespace gripforce::est {

struct GpUkfConfig {
  /// 1 σ of each raw GP input *as a predictor of the force*, by meaning: position [rad], torque [N·m],
  /// velocity [rad/s], wrist position [rad] (load() maps them onto the model's inputs; a model without
  /// velocity has the wrist, if any, at index 2). A rest input is a deterministic function of the motor's
  /// history (est::RestInputOperator): the play is 1-Lipschitz in q_m and takes the position's σ, the travel
  /// torque is an average of Γ and takes the torque's σ (including its Coulomb term, conservatively).
  /// Position: the 16-bit encoder quantum/√12 ≈ 3e-5 rad, rounded up to 1e-4 for timing jitter. Torque: what
  /// reaches the cable is Γ − F_cm sign(q̇_m) − …, and the GP cannot resolve the sign of the motor's Coulomb
  /// friction (GP2 has no velocity; GP3's is ambiguous near standstill), so Γ is uncertain by ±F_cm: σ =
  /// √(σ_sense² + F_cm²) = √(1.5e-3² + 0.01²) ≈ 0.01 N·m for the nominal drive (dynamic_ukf's
  /// motor_coulomb_nm). Velocity: the velocity filter's σ.
  GpVector input_sd{1e-4, 1e-2, 0.05, 1e-4};
  double force_rw_n_per_sqrt_s = 1.0;  ///< q: random walk of the grip force [N/√s]
  UnscentedParams unscented{};         ///< α, β, κ of the input sigma points (defaults 1, 2, 0)
  double max_dt_s = 0.05;              ///< longer gaps restart the force state at the next cycle [s]
};

/// Empty when usable, else a message naming the offending key.
[[nodiscard]] std::string validateGpUkfConfig(const GpUkfConfig& config);

class GpUkf final : public Estimator {
 public:
  /// Prepares both jaws; the kind follows the model (GP2 → GP2UKF, GP3 → GP3UKF). False with a message on a
  /// bad model or config.
  [[nodiscard]] bool load(const GpModel& model, GpVarianceMode mode, const GpUkfConfig& config,
                          std::string& error);
  [[nodiscard]] bool loaded() const { return loaded_; }
  [[nodiscard]] EstimatorKind kind() const override { return kind_; }
  void reset() override;
  void step(const CycleInput& in, CycleOutput& out) noexcept override;
  /// Predict only: the force state is held, its variance grows by q² dt.
  [[nodiscard]] JawFlags skip(double dt_s) noexcept override;
  /// P of a jaw's random-walk force state [N²].
  [[nodiscard]] double forceVarianceN2(std::size_t jaw) const { return jaws_[jaw].p_n2; }

  /// Last pseudo-measurement of a jaw: UT mean and its variance R = var_ut + var_gp [N, N²].
  [[nodiscard]] double lastMeasurement(std::size_t jaw) const { return jaws_[jaw].y_n; }
  [[nodiscard]] double lastMeasurementVariance(std::size_t jaw) const { return jaws_[jaw].r_n2; }

 private:
  struct Jaw {
    GpJawPredictor
        predictor;  ///< the centre point's full prediction; predictMean() at the other sigma points
    bool initialised = false;
    double force_n = 0.0;  ///< f
    double p_n2 = 0.0;     ///< P
    double y_n = 0.0;
    double r_n2 = 0.0;
  };

  GpUkfConfig config_{};
  GpFeatureBuilder builder_{};
  std::array<Jaw, kJaws> jaws_{};
  EstimatorKind kind_ = EstimatorKind::kGp2Ukf;
  std::size_t dims_ = 2;
  GpVector input_sd_{};               ///< config_.input_sd mapped onto the model's inputs, in their order
  UnscentedScalarWeights weights_{};  ///< of the 2D + 1 input sigma points, D = dims_ [WM00 eq. 15]
  bool loaded_ = false;
};

}  // namespace gripforce::est
