// SPDX-License-Identifier: MIT
#pragma once
// The interface every run-time estimator implements, so the daemon, `gripforce eval` and the tests drive
// GP2, GP3, GP2UKF, GP3UKF and the dynamic-model UKF the same way. step() is on the real-time path:
// no heap allocation, no exceptions, no I/O, no locks.
#include <array>
#include <cstddef>
#include <cstdint>

namespace gripforce::est {

inline constexpr std::size_t kMotors = 4;  ///< 0 roll, 1 wrist, 2 jaw left, 3 jaw right
inline constexpr std::size_t kJaws = 2;    ///< 0 left, 1 right

/// Which estimator produced an output; the numeric values are the protocol's estimator ids.
enum class EstimatorKind : std::uint8_t { kGp2 = 1, kGp3 = 2, kGp2Ukf = 3, kGp3Ukf = 4, kDynamicUkf = 5 };

/// Output flag bits; identical to the force-frame flags of docs/protocol.md.
namespace est_flags {
inline constexpr std::uint8_t kValid = 1u << 0;
inline constexpr std::uint8_t kStale = 1u << 1;
inline constexpr std::uint8_t kOutOfDistribution = 1u << 2;
inline constexpr std::uint8_t kClamped = 1u << 3;
inline constexpr std::uint8_t kDegraded = 1u << 4;
}  // namespace est_flags

/// One control cycle of motor feedback, in SI units, with motors indexed as in the protocol.
struct CycleInput {
  std::array<double, kMotors> position_rad{};  ///< motor (capstan) positions [rad]
  std::array<double, kMotors> torque_nm{};     ///< motor output torques [N·m]
  double dt_s = 1e-3;                          ///< time since the previous cycle [s]
};

/// One jaw's estimate of one cycle.
struct JawEstimate {
  double force_n = 0.0;    ///< estimated grip force [N]
  double sigma_n = -1.0;   ///< 1-σ uncertainty of a measured force [N]; negative = unknown
  std::uint8_t flags = 0;  ///< est_flags bits
};

using CycleOutput = std::array<JawEstimate, kJaws>;

class Estimator {
 public:
  virtual ~Estimator() = default;
  [[nodiscard]] virtual EstimatorKind kind() const = 0;
  /// Forget all history (filters restart from their priors at the next step).
  virtual void reset() = 0;
  /// A complete cycle arrived: estimate both jaws. Real-time safe.
  virtual void step(const CycleInput& in, CycleOutput& out) noexcept = 0;
  /// The cycle was stale or incomplete: advance time without a measurement (filters predict only, stateless
  /// estimators hold). The caller marks the output stale and never valid. Real-time safe.
  virtual void skip(double dt_s, CycleOutput& out) noexcept = 0;
};

}  // namespace gripforce::est
