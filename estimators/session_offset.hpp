// SPDX-License-Identifier: MIT
#pragma once
// Session-offset calibration of the drive torque (docs/estimators.md, "Session offset").
//
// A drive's reported torque carries an offset that changes between sessions (current-sensor offset, cable
// re-tensioning after a tool change): at equal load and true force it moved by 5-6 mN·m between two MRDLab
// sessions, +1.2 to +1.5 N of GP2 bias that nothing flagged. Without a force sensor the offset is visible in
// free motion, where the jaw torque is friction alone:
//
//   τ = c + f_c·tanh(q̇/v_c) + b·q̇        (jaw open, F = 0; moving cycles |q̇| ≥ min_speed only)
//
// fitted by least squares on a window where the jaw moves both ways. c of this session minus c of the
// training session's window (the same start-up routine) is the offset δ, subtracted from the jaw torque
// before any estimator sees it. The friction terms are refitted each session, so a change of lubrication does
// not leak into δ.
//
// SessionOffsetEstimator wraps any estimator: mode "fixed" subtracts a configured δ; mode "startup" fits δ
// on the first window_s of every run (the jaw must be free then, e.g. the instrument engagement routine),
// marks every output of that window kUncalibrated and not valid, then resets the inner estimator and runs it
// on corrected torque. A jaw whose fit fails (too few moving cycles either way, |δ| > max_offset_nm) stays
// kUncalibrated and is never valid in that run. step()/skip() are real-time safe: fixed-size, no allocation.
#include <array>
#include <cstdint>
#include <memory>
#include <string>

#include <Eigen/Core>

#include "estimators/estimator.hpp"
#include "estimators/velocity_filter.hpp"

namespace gripforce::est {

enum class SessionOffsetMode : std::uint8_t {
  kOff = 0,      ///< torque passed through unchanged
  kFixed = 1,    ///< torque_offset_nm subtracted (from `gripforce offset --reference`)
  kStartup = 2,  ///< δ fitted on the first window_s of each run against reference_offset_nm
};
/// "off", "fixed", "startup".
[[nodiscard]] const char* toString(SessionOffsetMode mode);

/// `[session_offset]`: one config struct (defaults here, keys in config/gripforced.toml).
struct SessionOffsetConfig {
  SessionOffsetMode mode = SessionOffsetMode::kOff;
  std::array<double, kJaws> torque_offset_nm{};     ///< fixed: δ subtracted from each jaw's torque [N·m]
  std::array<double, kJaws> reference_offset_nm{};  ///< startup: c of the training session's window [N·m]
  double window_s = 3.0;              ///< startup: free-motion window from the run's first cycle [s]
  double min_speed_rad_s = 0.05;      ///< slower motor cycles are at rest (stiction band) and not fitted
  double coulomb_speed_rad_s = 0.02;  ///< v_c of the tanh friction sign [rad/s]
  std::int64_t min_cycles_per_direction = 200;  ///< moving cycles needed each way for a fit
  double max_offset_nm = 0.05;                  ///< startup: a larger |δ| is a failed calibration [N·m]
  /// A fit whose residual RMS is larger is not free motion (the jaw gripped, or a load): no offset [N·m].
  double max_residual_rms_nm = 0.005;
};

/// Empty if usable, else the bad key and its range.
[[nodiscard]] std::string validateSessionOffsetConfig(const SessionOffsetConfig& config);

/// Visits every number of `[session_offset]` as f(key, value&, min, max): the one key list the daemon's
/// parser reads and `gripforce offset` writes. `mode` is handled beside it.
template <typename Config, typename F>
void forEachSessionOffsetNumber(Config& c, F&& f) {
  f("torque_offset_left_nm", c.torque_offset_nm[0], -0.3, 0.3);
  f("torque_offset_right_nm", c.torque_offset_nm[1], -0.3, 0.3);
  f("reference_offset_left_nm", c.reference_offset_nm[0], -0.3, 0.3);
  f("reference_offset_right_nm", c.reference_offset_nm[1], -0.3, 0.3);
  f("window_s", c.window_s, 0.1, 600.0);
  f("min_speed_rad_s", c.min_speed_rad_s, 1e-4, 100.0);
  f("coulomb_speed_rad_s", c.coulomb_speed_rad_s, 1e-5, 100.0);
  f("max_offset_nm", c.max_offset_nm, 1e-5, 0.3);
  f("max_residual_rms_nm", c.max_residual_rms_nm, 1e-5, 0.3);
}

/// Why a free-motion fit has no offset.
enum class FreeMotionFitStatus : std::uint8_t {
  kOk = 0,
  kTooFewForward,   ///< fewer than min_cycles_per_direction cycles with q̇ ≥ min_speed
  kTooFewBackward,  ///< the same with q̇ ≤ −min_speed
  kSingular,        ///< the regressors are collinear (e.g. constant speed each way)
  kPoorFit,         ///< residual RMS > max_residual_rms_nm: the torque is not free-motion friction
  kTooLarge,        ///< startup: |δ| > max_offset_nm
};
[[nodiscard]] const char* toString(FreeMotionFitStatus status);

/// Least squares of τ = c + f_c·tanh(q̇/v_c) + b·q̇ over moving cycles, accumulated as normal equations.
class FreeMotionFit {
 public:
  static constexpr int kTerms = 3;  ///< c, f_c, b
  using Vector = Eigen::Matrix<double, kTerms, 1>;
  using Matrix = Eigen::Matrix<double, kTerms, kTerms>;

  struct Result {
    FreeMotionFitStatus status = FreeMotionFitStatus::kTooFewForward;
    double offset_nm = 0.0;            ///< c [N·m]
    double offset_se_nm = 0.0;         ///< its standard error (white residuals) [N·m]
    double coulomb_nm = 0.0;           ///< f_c [N·m]
    double viscous_nm_s = 0.0;         ///< b [N·m·s/rad]
    double residual_rms_nm = 0.0;      ///< RMS of the fit's residual [N·m]
    std::int64_t forward_cycles = 0;   ///< fitted cycles with q̇ > 0
    std::int64_t backward_cycles = 0;  ///< fitted cycles with q̇ < 0
  };

  FreeMotionFit() : FreeMotionFit(SessionOffsetConfig{}) {}
  explicit FreeMotionFit(const SessionOffsetConfig& config);
  void reset() noexcept;
  /// One cycle of motor velocity [rad/s] and drive torque [N·m]; cycles at rest are counted out.
  void add(double velocity_rad_s, double torque_nm) noexcept;
  /// The fit of every cycle added so far (status kOk or why not).
  [[nodiscard]] Result solve() const noexcept;
  /// Adds another fit's sums (pooling logs offline).
  void merge(const FreeMotionFit& other) noexcept;

 private:
  double min_speed_rad_s_;
  double coulomb_speed_rad_s_;
  std::int64_t min_cycles_;
  double max_residual_rms_nm_;
  Matrix a_ = Matrix::Zero();  ///< Σ φφᵀ
  Vector b_ = Vector::Zero();  ///< Σ φτ
  double tt_ = 0.0;            ///< Σ τ²
  std::int64_t forward_ = 0;
  std::int64_t backward_ = 0;
};

/// The motor-velocity filter of a free-motion window at the control period (GP3's filter).
[[nodiscard]] VelocityFilterConfig freeMotionVelocityConfig(double control_period_s);
/// One cycle of a jaw into its window: the velocity from the filter, then the fit. The one rule the daemon's
/// start-up window and `gripforce offset` share. Real-time safe.
void addFreeMotionCycle(VelocityFilter& velocity, FreeMotionFit& fit, double position_rad, double torque_nm,
                        double dt_s) noexcept;

/// Where a jaw's calibration stands.
enum class SessionOffsetState : std::uint8_t {
  kOff = 0,          ///< no correction
  kFixed = 1,        ///< the configured δ applies
  kCalibrating = 2,  ///< startup window running: outputs uncalibrated
  kCalibrated = 3,   ///< startup fit done: δ applies
  kFailed = 4,       ///< startup fit failed: outputs uncalibrated for the rest of the run
};
[[nodiscard]] const char* toString(SessionOffsetState state);

struct SessionOffsetStatus {
  std::array<SessionOffsetState, kJaws> state{};
  std::array<double, kJaws> offset_nm{};           ///< δ subtracted now [N·m] (0 unless kFixed/kCalibrated)
  std::array<FreeMotionFit::Result, kJaws> fit{};  ///< the startup fit (kCalibrated, kFailed)
  // The running window: a hot reload during it carries these over, so the window continues, never restarts.
  double window_elapsed_s = 0.0;                      ///< time into the startup window [s]
  std::array<FreeMotionFit, kJaws> window_fit;        ///< its sums so far
  std::array<VelocityFilter, kJaws> window_velocity;  ///< its velocity filters
};

/// "left calibrated, offset +0.00500 N m (c +0.00501 +- 0.00004); right failed: <why>" (reports; allocates).
[[nodiscard]] std::string describe(const SessionOffsetStatus& status);

class SessionOffsetEstimator final : public Estimator {
 public:
  /// `inner` must not be null; `config` must pass validateSessionOffsetConfig.
  SessionOffsetEstimator(std::unique_ptr<Estimator> inner, const SessionOffsetConfig& config,
                         const InstrumentMap& instrument, double control_period_s);

  [[nodiscard]] EstimatorKind kind() const override { return inner_->kind(); }
  /// Restarts the inner estimator and, in startup mode, the calibration window.
  void reset() override;
  void step(const CycleInput& in, CycleOutput& out) noexcept override;
  [[nodiscard]] JawFlags skip(double dt_s) noexcept override;
  [[nodiscard]] const SessionOffsetStatus* sessionOffset() const noexcept override { return &status_; }
  /// A hot-reloaded estimator continues the session: a finished calibration is kept, not refitted with the
  /// jaw possibly closed on tissue, and a running window continues where it was.
  void continueSession(const SessionOffsetStatus& previous) noexcept override;

  [[nodiscard]] const Estimator& inner() const { return *inner_; }

 private:
  void finishCalibration() noexcept;

  std::unique_ptr<Estimator> inner_;
  SessionOffsetConfig config_;
  InstrumentMap instrument_;
  double control_period_s_;
  SessionOffsetStatus status_{};  ///< the whole session state, the running window included
};

}  // namespace gripforce::est
