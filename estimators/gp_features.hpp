// SPDX-License-Identifier: MIT
#pragma once
// The GP input vector of each jaw, built from one cycle of motor feedback. Training and run time use this
// same code, so the model sees at run time exactly the inputs it was trained on.
//   x = ( q_m − c·q_wrist   (c = 0 unless coupling compensation)   [rad]
//         Γ                 jaw motor torque                        [N·m]
//         q̇_m               (GP3) VelocityFilter on q_m             [rad/s]
//         q_wrist           (optional) wrist motor position         [rad]
//         rest              (optional) RestInputOperator on (q_m, Γ) [N·m or rad] )
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>

#include "estimators/estimator.hpp"
#include "estimators/gp_model.hpp"
#include "estimators/velocity_filter.hpp"

namespace gripforce::est {

[[nodiscard]] const char* toString(RestInput r);  ///< "none", "torque", "play"
/// An input's name with its unit, as reports and `gripforce inspect` print it ("q_m_rad", "tau_nm",
/// "qdot_m_rad_s", "q_wrist_rad", "rest_torque_nm", "rest_play_rad"; "q_m_minus_c_q_wrist_rad" with coupling
/// compensation).
[[nodiscard]] const char* inputName(GpInput input, bool coupling_compensation);
/// "torque" / "play" → out; false on anything else ("none" too: no rest input is not a kind to choose).
[[nodiscard]] bool parseRestInput(const std::string& name, RestInput& out);

/// The rest input of one jaw, a function of the motor's (q_m, Γ) history that needs no velocity threshold:
///
/// kTravelTorque, travel constant L: the drive torque averaged over the last L rad of motor travel,
///   m_k = m_{k−1} + a_k (Γ_k − m_{k−1}),   a_k = min(1, |q_k − q_{k−1}| / min(t_k, L)),   m_0 = Γ_0   [N·m],
///   t_k the motor travel since the start (a_k = 1 while t_k = 0): until t reaches L, the travel-weighted
///   mean of Γ over all the travel so far (the present Γ before the motor has moved), then over the last L.
///   A first-order filter in travel instead of time: while the motor moves it follows Γ (lagging by about L
///   of travel); when the motor stops it holds the torque that moved it, which says which way friction acted
///   and how large the load was. Inside the stiction band Γ itself can lie anywhere between the two
///   (docs/gp.md).
/// kPlay, half-width S: the play (backlash) operator of Krasnosel'skii & Pokrovskii, the elementary operator
/// of
///   the Prandtl–Ishlinskii model,
///   p_k = min(max(p_{k−1}, q_k − S), q_k + S),   r_k = q_k − p_k ∈ [−S, S],   p_0 = q_0 (r_0 = 0)   [rad]:
///   the signed motor travel since the last reversal, saturated at ±S (which side of the band, how far into
///   it).
///
/// A non-finite q or Γ gives NaN and leaves the state as it was; a lost cycle (no update) keeps the state, so
/// the next update sees the whole travel. No allocation. Until the motor has travelled L (or S) in all since
/// the start, the state is the start's guess (m_0 = Γ_0, p_0 = q_0), not yet a memory: warm() says when it
/// is.
class RestInputOperator {
 public:
  RestInputOperator() = default;
  RestInputOperator(RestInput kind, double travel_rad) : kind_(kind), travel_rad_(travel_rad) {}

  /// Forget the history: the next update starts the operator (m_0 = Γ_0, p_0 = q_0).
  void reset() noexcept {
    started_ = false;
    travelled_rad_ = 0.0;
  }

  /// The motor has moved at least L (or S) since the start: the state reflects its history.
  [[nodiscard]] bool warm() const noexcept {
    return kind_ == RestInput::kNone || travelled_rad_ >= travel_rad_;
  }

  /// The rest input for motor position q_rad [rad] and torque tau_nm [N·m].
  [[nodiscard]] double update(double q_rad, double tau_nm) noexcept {
    if (!std::isfinite(q_rad) || !std::isfinite(tau_nm)) return std::numeric_limits<double>::quiet_NaN();
    if (!started_) {
      state_ = kind_ == RestInput::kPlay ? q_rad : tau_nm;
      q_prev_rad_ = q_rad;
      started_ = true;
      return kind_ == RestInput::kPlay ? 0.0 : tau_nm;
    }
    const double step_rad = std::fabs(q_rad - q_prev_rad_);
    travelled_rad_ = std::min(travelled_rad_ + step_rad, travel_rad_);
    q_prev_rad_ = q_rad;
    if (kind_ == RestInput::kPlay) {
      state_ = std::min(std::max(state_, q_rad - travel_rad_), q_rad + travel_rad_);
    } else {
      // a = Δq / min(travel so far, L): the travel-weighted mean of Γ over all the travel until it reaches L
      // (a = 1 before any: no memory yet, the present torque), then over the last L.
      state_ += (travelled_rad_ > 0.0 ? std::min(1.0, step_rad / travelled_rad_) : 1.0) * (tau_nm - state_);
    }
    return kind_ == RestInput::kPlay ? q_rad - state_ : state_;
  }

 private:
  RestInput kind_ = RestInput::kNone;
  double travel_rad_ = 1.0;     ///< L or S [rad], > 0
  double state_ = 0.0;          ///< m [N·m] (travel torque) or p [rad] (play)
  double q_prev_rad_ = 0.0;     ///< q of the last update [rad]
  double travelled_rad_ = 0.0;  ///< motor travel since the start, saturated at travel_rad_ [rad]
  bool started_ = false;        ///< state_ holds a value
};

class GpFeatureBuilder {
 public:
  explicit GpFeatureBuilder(const GpFeatureConfig& config = {});

  [[nodiscard]] const GpFeatureConfig& config() const { return config_; }
  [[nodiscard]] std::size_t dims() const { return config_.dims(); }

  /// Forget the velocity filters' and the rest inputs' history.
  void reset();

  /// Inputs of both jaws for one complete cycle (advances GP3's velocity filters by in.dt_s, so lost cycles
  /// are predicted over, not taken as one period). Real-time safe.
  void build(const CycleInput& in, std::array<GpVector, kJaws>& out) noexcept;

  /// A jaw's rest input has seen its travel L (or S) since the start (always true without a rest input).
  /// Training leaves out the samples before (tools/gp_dataset.cpp): their rest input is the start's guess.
  /// One jaw suffices: the jaws of a grasp move together, and a jaw whose motor never moves (a bench with one
  /// jaw recorded) must not keep the other's samples out.
  [[nodiscard]] bool restWarm() const noexcept { return rest_[0].warm() || rest_[1].warm(); }

  /// A cycle whose inputs never arrived (dt_s since the previous one): GP3's filters predict only; the rest
  /// inputs keep their state (the next cycle sees the motor's whole travel).
  void skip(double dt_s) noexcept;

 private:
  GpFeatureConfig config_;
  GpInputLayout layout_;  ///< config_.layout(), computed once
  std::array<VelocityFilter, kJaws> velocity_;
  std::array<RestInputOperator, kJaws> rest_;
};

}  // namespace gripforce::est
