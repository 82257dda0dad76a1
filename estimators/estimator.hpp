// SPDX-License-Identifier: MIT
#pragma once
// The interface every run-time estimator implements, so the daemon, `gripforce eval` and the tests drive
// GP2, GP3, GP2UKF, GP3UKF and the dynamic-model UKF the same way. step() is on the real-time path:
// no heap allocation, no exceptions, no I/O, no locks.
#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>

namespace gripforce::est {

inline constexpr std::size_t kMotors = 4;  ///< motor slots of a cycle (the default map: roll, wrist, jaws)
inline constexpr std::size_t kJaws = 2;    ///< 0 left, 1 right

/// Which motor of a cycle drives what: the one instrument map, read from `[protocol]` and handed to every
/// estimator (a GP model stores the map it was trained with, and loading checks it against this one).
struct InstrumentMap {
  std::array<std::uint8_t, kJaws> jaw_motor{2, 3};  ///< motor index driving the left, right jaw
  std::uint8_t wrist_motor = 1;                     ///< motor index of the wrist (cable coupling)

  friend bool operator==(const InstrumentMap&, const InstrumentMap&) = default;
};

/// Which estimator produced an output: the one estimator identity, used by the configuration, the models,
/// the daemon and the protocol. The numeric values are the force frame's estimator id (byte 6).
enum class EstimatorKind : std::uint8_t {
  kNone = 0,  ///< no estimator (degraded output)
  kGp2 = 1,
  kGp3 = 2,
  kGp2Ukf = 3,
  kGp3Ukf = 4,
  kDynamicUkf = 5,
};
/// Every estimator, in id order.
inline constexpr std::array<EstimatorKind, 5> kEstimatorKinds{EstimatorKind::kGp2, EstimatorKind::kGp3,
                                                              EstimatorKind::kGp2Ukf, EstimatorKind::kGp3Ukf,
                                                              EstimatorKind::kDynamicUkf};
/// The configuration and command-line name: "gp2", "gp3", "gp2ukf", "gp3ukf", "dynamic_ukf" ("none").
[[nodiscard]] const char* toString(EstimatorKind kind);
/// The estimator of a configuration name; nullopt if it names none of kEstimatorKinds.
[[nodiscard]] std::optional<EstimatorKind> estimatorKindFromString(std::string_view name);
/// The GP model an estimator runs on: kGp2 for GP2 and GP2UKF, kGp3 for GP3 and GP3UKF, kNone otherwise.
[[nodiscard]] EstimatorKind gpModelKind(EstimatorKind kind);

/// Output flag bits: the force frame's flags byte (docs/protocol.md), defined once here (the codec's
/// drv::force_flags is this namespace).
namespace est_flags {
inline constexpr std::uint8_t kValid = 1u << 0;              ///< the force may be used
inline constexpr std::uint8_t kStale = 1u << 1;              ///< input cycle stale or incomplete
inline constexpr std::uint8_t kOutOfDistribution = 1u << 2;  ///< input outside the model's training data
inline constexpr std::uint8_t kClamped = 1u << 3;   ///< bounded by a filter or saturated in its field
inline constexpr std::uint8_t kDegraded = 1u << 4;  ///< no model, a drive not ready, or a failed step
inline constexpr std::uint8_t kOverrun = 1u << 5;   ///< the previous cycle overran its deadline (the loop)
inline constexpr std::uint8_t kInconsistent = 1u << 6;  ///< a motor sent two different frames for the cycle
/// The session-offset calibration (estimators/session_offset.hpp) is running or failed: never valid.
inline constexpr std::uint8_t kUncalibrated = 1u << 7;
/// A bit and its name, as reports and CSV columns spell it.
struct FlagName {
  std::uint8_t bit;
  const char* name;
};
/// Every bit above, in bit order.
inline constexpr std::array<FlagName, 8> kNames{{{kValid, "valid"},
                                                 {kStale, "stale"},
                                                 {kOutOfDistribution, "ood"},
                                                 {kClamped, "clamped"},
                                                 {kDegraded, "degraded"},
                                                 {kOverrun, "overrun"},
                                                 {kInconsistent, "inconsistent"},
                                                 {kUncalibrated, "uncalibrated"}}};
}  // namespace est_flags

/// One control cycle of motor feedback, in SI units, with motors indexed as in the protocol.
struct CycleInput {
  std::array<double, kMotors> position_rad{};  ///< motor (capstan) positions [rad]
  std::array<double, kMotors> torque_nm{};     ///< motor output torques [N·m]
  double dt_s = 1e-3;                          ///< time since the previous cycle [s]
  /// Per jaw: its drive inputs are usable (drv::jawInputsReady: no drive faulted, its own drive enabled).
  /// Set by the cycle processor; the session-offset window fits only ready jaws.
  std::array<bool, kJaws> jaw_inputs_ready{true, true};
};

/// One jaw's estimate of one cycle.
struct JawEstimate {
  double force_n = 0.0;    ///< estimated grip force [N]
  double sigma_n = -1.0;   ///< 1-σ uncertainty of the true force [N] (no sensor noise); negative = unknown
  std::uint8_t flags = 0;  ///< est_flags bits
};

using CycleOutput = std::array<JawEstimate, kJaws>;
/// Per-jaw est_flags bits.
using JawFlags = std::array<std::uint8_t, kJaws>;

struct SessionOffsetStatus;  // estimators/session_offset.hpp

class Estimator {
 public:
  virtual ~Estimator() = default;
  [[nodiscard]] virtual EstimatorKind kind() const = 0;
  /// Forget all history (filters restart from their priors at the next step).
  virtual void reset() = 0;
  /// A complete cycle arrived: estimate both jaws. Real-time safe.
  virtual void step(const CycleInput& in, CycleOutput& out) noexcept = 0;
  /// The cycle was stale or incomplete: advance time by dt_s without a measurement (filters predict only,
  /// stateless estimators do nothing). It computes no output: the caller holds its last output, marked stale
  /// and never valid. Returns per jaw the flags the step raised (kDegraded if a filter failed and restarts at
  /// the next measurement). Real-time safe.
  [[nodiscard]] virtual JawFlags skip(double dt_s) noexcept = 0;
  /// The session-offset calibration this estimator applies (a SessionOffsetEstimator), else nullptr.
  [[nodiscard]] virtual const SessionOffsetStatus* sessionOffset() const noexcept { return nullptr; }
  /// Hot reload: take over the previous estimator's session state (its finished calibration). Real-time
  /// safe. Estimators without session state ignore it.
  virtual void continueSession(const SessionOffsetStatus& /*previous*/) noexcept {}
};

}  // namespace gripforce::est
