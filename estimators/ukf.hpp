// SPDX-License-Identifier: MIT
#pragma once
// Fixed-size unscented transform and square-root unscented Kalman filter (additive noise).
//
// References (equation numbers are the papers'):
//   [WM00] E. A. Wan, R. van der Merwe, "The unscented Kalman filter for nonlinear estimation", AS-SPCC 2000:
//          scaled sigma points eq. (15), weights eq. (15), UKF time/measurement update Algorithm 3.1.
//   [MW01] R. van der Merwe, E. A. Wan, "The square-root unscented Kalman filter for state and parameter
//          estimation", ICASSP 2001 (the filter the dynamic-model paper cites as [18]): Algorithm 3.1,
//          eqs. (19)-(29) with the QR and Cholesky-update steps.
//   [JU97] S. J. Julier, J. K. Uhlmann, "A new extension of the Kalman filter to nonlinear systems", 1997.
//
// Why the square-root form: the covariance is carried as its lower Cholesky factor S (P = S Sᵀ), so P is
// symmetric by construction and positive definite as long as diag(S) > 0, which every step checks. The
// standard form needs a Cholesky factorisation of P at every step anyway and fails when rounding makes P
// indefinite (a real risk with the stiff cable model, whose states span 8 orders of magnitude); the
// square-root form degrades far more gracefully and costs the same (one QR of an n × 3n matrix replaces
// one n × n Cholesky). A step that still loses positive definiteness, or produces a non-finite number,
// is reported (UkfStatus), leaves no NaN behind: the filter restores the prior given to reset() and the
// caller flags its output.
//
// Everything is sized at compile time; no step allocates (tests/ukf_test.cpp checks with AllocationScope).
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cmath>
#include <cstdint>

namespace gripforce::est {

template <int N>
using Vector = Eigen::Matrix<double, N, 1>;
template <int N>
using Covariance = Eigen::Matrix<double, N, N>;
/// Lower-triangular Cholesky factor S of a covariance, P = S Sᵀ.
template <int N>
using SquareRoot = Eigen::Matrix<double, N, N>;
/// Number of scaled sigma points of an N-dimensional Gaussian.
template <int N>
inline constexpr int kSigmaPointCount = 2 * N + 1;
/// Sigma points of an N-dimensional Gaussian mapped into an R-dimensional space, one per column.
template <int R, int N>
using SigmaPoints = Eigen::Matrix<double, R, kSigmaPointCount<N>>;

/// Scaled unscented transform parameters [WM00 eq. 15]. Defaults α = 1, β = 2, κ = 0 give λ = 0: the
/// sigma points sit at ±√n σ and all covariance weights are positive (W₀ᶜ = 2), the most robust choice for
/// a low-dimensional, stiff model. α = 1e-3 (the [WM00] suggestion for high dimensions) makes W₀ large and
/// negative and is supported, not recommended here.
struct UnscentedParams {
  double alpha = 1.0;  ///< spread of the sigma points around the mean, 0 < α ≤ 1 [-]
  double beta = 2.0;   ///< prior-distribution knowledge; 2 is optimal for a Gaussian [-]
  double kappa = 0.0;  ///< secondary scaling, usually 0 or 3 − n [-]
};

/// Result of a filter step.
enum class UkfStatus : std::uint8_t {
  kOk = 0,
  kBadParameters,        ///< n + λ ≤ 0, or a noise/prior covariance is not positive definite
  kNotPositiveDefinite,  ///< a square-root factor lost positive definiteness; filter re-initialised
  kNonFinite,            ///< the model produced Inf/NaN; filter re-initialised
};

/// Sigma-point weights [WM00 eq. 15]:
///   λ = α²(n + κ) − n,   W₀ᵐ = λ/(n + λ),   W₀ᶜ = λ/(n + λ) + (1 − α² + β),   Wᵢᵐ = Wᵢᶜ = 1/(2(n + λ)),
///   sigma points χ₀ = x̄, χᵢ = x̄ + γ Sᵢ, χᵢ₊ₙ = x̄ − γ Sᵢ (Sᵢ the i-th column of S), γ = √(n + λ).
/// The four distinct values, for a dimension n known at run time (the GP-UKF's input dimension follows the
/// model); UnscentedWeights<N> spreads them over its 2N + 1 entries.
struct UnscentedScalarWeights {
  double lambda = 0.0;       ///< λ
  double gamma = 0.0;        ///< √(n + λ)
  double mean0 = 0.0;        ///< W₀ᵐ
  double covariance0 = 0.0;  ///< W₀ᶜ
  double other = 0.0;        ///< Wᵢᵐ = Wᵢᶜ of every point i ≥ 1

  /// False when n + λ ≤ 0 (no valid sigma-point set) or a parameter is not finite.
  [[nodiscard]] bool compute(int dims, const UnscentedParams& p) {
    const double n = dims;  // NOLINT(readability-identifier-naming): n of [WM00]
    lambda = p.alpha * p.alpha * (n + p.kappa) - n;
    if (!(n + lambda > 0.0) || !std::isfinite(lambda) || !std::isfinite(p.beta)) return false;
    gamma = std::sqrt(n + lambda);
    other = 1.0 / (2.0 * (n + lambda));
    mean0 = lambda / (n + lambda);
    covariance0 = lambda / (n + lambda) + (1.0 - p.alpha * p.alpha + p.beta);
    return true;
  }
};

/// The weights of the 2N + 1 sigma points of an N-dimensional Gaussian (UnscentedScalarWeights for n = N).
template <int N>
struct UnscentedWeights {
  Vector<kSigmaPointCount<N>> mean;        ///< Wᵐ
  Vector<kSigmaPointCount<N>> covariance;  ///< Wᶜ
  double lambda = 0.0;                     ///< λ
  double gamma = 0.0;                      ///< √(n + λ)

  /// False when n + λ ≤ 0 (no valid sigma-point set).
  [[nodiscard]] bool compute(const UnscentedParams& p) {
    UnscentedScalarWeights w;
    if (!w.compute(N, p)) return false;
    lambda = w.lambda;
    gamma = w.gamma;
    mean.setConstant(w.other);
    covariance = mean;
    mean(0) = w.mean0;
    covariance(0) = w.covariance0;
    return true;
  }
};

/// Scaled sigma points of N(x, S Sᵀ), one per column.
template <int N>
void sigmaPoints(const UnscentedWeights<N>& w, const Vector<N>& x, const SquareRoot<N>& s,
                 SigmaPoints<N, N>& chi) noexcept {
  chi.col(0) = x;
  for (int i = 0; i < N; ++i) {
    chi.col(1 + i) = x + w.gamma * s.col(i);
    chi.col(1 + N + i) = x - w.gamma * s.col(i);
  }
}

/// Rank-one update (sign > 0) or downdate (sign < 0) of a lower Cholesky factor in place:
/// S Sᵀ ← S Sᵀ + sign · v vᵀ (the "cholupdate" of [MW01] eq. 20). v is destroyed. Returns false when a
/// downdate would make the matrix indefinite, or on a non-finite or non-positive pivot; S is then invalid.
template <int N>
[[nodiscard]] bool choleskyRankOne(SquareRoot<N>& s, Vector<N> v, double sign) noexcept {
  for (int k = 0; k < N; ++k) {
    const double skk = s(k, k);
    const double r2 = skk * skk + sign * v(k) * v(k);
    if (!(r2 > 0.0) || !(skk > 0.0) || !std::isfinite(r2)) return false;
    const double r = std::sqrt(r2);
    const double c = r / skk;
    const double sn = v(k) / skk;
    s(k, k) = r;
    for (int i = k + 1; i < N; ++i) {
      s(i, k) = (s(i, k) + sign * sn * v(i)) / c;
      v(i) = c * v(i) - sn * s(i, k);
    }
  }
  return true;
}

/// In-place Householder triangularisation of a tall fixed-size matrix: on return the top C rows hold the R
/// factor of A = QR (Q is not formed). Written out because Eigen's HouseholderQR takes a blocked path that
/// builds a dynamic-size triangular factor, i.e. allocates, even for fixed-size matrices.
template <int Rows, int C>
void householderTriangularise(Eigen::Matrix<double, Rows, C>& a) noexcept {
  static_assert(Rows >= C, "tall matrix expected");
  Vector<Rows> v;
  for (int k = 0; k < C; ++k) {
    const int len = Rows - k;
    const double norm = a.col(k).tail(len).norm();
    if (norm == 0.0) continue;
    const double alpha = a(k, k) > 0.0 ? -norm : norm;
    v.tail(len) = a.col(k).tail(len);
    v(k) -= alpha;
    const double vv = v.tail(len).squaredNorm();
    if (vv == 0.0) continue;
    a(k, k) = alpha;
    a.col(k).tail(len - 1).setZero();
    for (int j = k + 1; j < C; ++j) {
      const double tau = 2.0 * v.tail(len).dot(a.col(j).tail(len)) / vv;
      a.col(j).tail(len) -= tau * v.tail(len);
    }
  }
}

/// Lower factor of Σᵢ₌₁..₂ₙ Wᵢᶜ dᵢdᵢᵀ + Sₐ Sₐᵀ + W₀ᶜ d₀d₀ᵀ from the deviations d (R × (2N+1)) and an additive
/// noise factor Sₐ (R × R): QR of the compound matrix [√W₁ᶜ d₁..₂ₙ, Sₐ] [MW01 eqs. 19, 24], then a rank-one
/// update or downdate with d₀ by the sign of W₀ᶜ [MW01 eqs. 20, 25]. False when not positive definite.
template <int R, int N>
[[nodiscard]] bool unscentedSqrtCovariance(const UnscentedWeights<N>& w, const SigmaPoints<R, N>& d,
                                           const SquareRoot<R>& noise, SquareRoot<R>& out) noexcept {
  // Aᵀ is (2N + R) × R, so its R factor is R × R with AᵀA = RᵀR = the covariance, S = Rᵀ.
  Eigen::Matrix<double, 2 * N + R, R> at;
  const double sw = std::sqrt(w.covariance(1));
  at.template topRows<2 * N>() = sw * d.template rightCols<2 * N>().transpose();
  at.template bottomRows<R>() = noise.transpose();
  householderTriangularise<2 * N + R, R>(at);
  out = at.template topRows<R>().template triangularView<Eigen::Upper>().transpose();
  // Householder reflections leave diagonal signs arbitrary; a Cholesky factor has a positive diagonal.
  for (int i = 0; i < R; ++i) {
    if (out(i, i) < 0.0) out.col(i) = -out.col(i);
  }
  const double w0 = w.covariance(0);
  if (w0 == 0.0) return out.diagonal().minCoeff() > 0.0;
  return choleskyRankOne<R>(out, std::sqrt(std::abs(w0)) * d.col(0), w0 > 0.0 ? 1.0 : -1.0);
}

/// Unscented transform of N(x, S Sᵀ) through y = f(x) [WM00 eqs. 15-18], full (not square-root)
/// covariance: used where only the moments are needed (tests, the GP-UKF output).
template <int N, int R, class F>
void unscentedTransform(const UnscentedWeights<N>& w, const Vector<N>& x, const SquareRoot<N>& s, F&& f,
                        Vector<R>& mean, Covariance<R>& cov) noexcept {
  SigmaPoints<N, N> chi;
  sigmaPoints<N>(w, x, s, chi);
  SigmaPoints<R, N> y;
  for (int i = 0; i < kSigmaPointCount<N>; ++i) y.col(i) = f(Vector<N>(chi.col(i)));
  mean = y * w.mean;
  cov.setZero();
  for (int i = 0; i < kSigmaPointCount<N>; ++i) {
    const Vector<R> d = y.col(i) - mean;
    cov.noalias() += w.covariance(i) * d * d.transpose();
  }
}

/// Square-root UKF with additive process and measurement noise [MW01 Algorithm 3.1].
///   predict(f):   x⁻ = Σ Wᵐ f(χ),  S⁻ = qr{[√W₁ᶜ(f(χ)₁..₂ₙ − x⁻), √Q]} ⊕ cholupdate(f(χ)₀ − x⁻, W₀ᶜ)
///   update(h, z): sigma points redrawn from (x⁻, S⁻) so they carry Q [MW01 after eq. 21];
///                 ẑ = Σ Wᵐ h(χ),  S_z likewise with √R,  P_xz = Σ Wᶜ(χ − x⁻)(h(χ) − ẑ)ᵀ,
///                 K = (P_xz / S_zᵀ) / S_z,  x = x⁻ + K(z − ẑ),  S = cholupdate(S⁻, K S_z, −1).
/// f maps a state to the next state (capture the input and dt in the callable); h maps a state to a
/// measurement. Both are called by value, with no std::function, so the compiler inlines them.
template <int N, int M>
class SquareRootUkf {
 public:
  static constexpr int kStateDim = N;
  static constexpr int kMeasurementDim = M;
  static constexpr int kSigmaPoints = kSigmaPointCount<N>;
  using State = Vector<N>;
  using Measurement = Vector<M>;
  using StateSigmaPoints = SigmaPoints<N, N>;
  using MeasurementSigmaPoints = SigmaPoints<M, N>;
  static_assert(N > 0 && M > 0 && N <= 32, "fixed-size filter: keep N small");

  /// Configure the sigma points. Returns kBadParameters when n + λ ≤ 0.
  [[nodiscard]] UkfStatus configure(const UnscentedParams& params) {
    params_ = params;
    return weights_.compute(params) ? UkfStatus::kOk : UkfStatus::kBadParameters;
  }

  /// Set the state and its covariance; they are also the prior restored after a failed step.
  [[nodiscard]] UkfStatus reset(const State& x0, const Covariance<N>& p0) {
    SquareRoot<N> s0;
    if (!lowerFactor<N>(p0, s0) || !x0.allFinite()) return UkfStatus::kBadParameters;
    x_ = x_init_ = x0;
    s_ = s_init_ = s0;
    return UkfStatus::kOk;
  }

  /// Additive process noise covariance Q of one predict() call.
  [[nodiscard]] UkfStatus setProcessNoise(const Covariance<N>& q) {
    return lowerFactor<N>(q, sq_) ? UkfStatus::kOk : UkfStatus::kBadParameters;
  }
  /// Process noise given directly as a lower factor (e.g. diagonal of standard deviations): no
  /// factorisation, so it is real-time safe to call every step.
  void setProcessNoiseSqrt(const SquareRoot<N>& sq) noexcept { sq_ = sq; }
  /// Additive measurement noise covariance R.
  [[nodiscard]] UkfStatus setMeasurementNoise(const Covariance<M>& r) {
    return lowerFactor<M>(r, sr_) ? UkfStatus::kOk : UkfStatus::kBadParameters;
  }

  /// Time update [MW01 eqs. 17-20]. Real-time safe.
  template <class F>
  [[nodiscard]] UkfStatus predict(F&& f) noexcept {
    sigmaPoints<N>(weights_, x_, s_, chi_);
    for (int i = 0; i < kSigmaPoints; ++i) chi_.col(i) = f(State(chi_.col(i)));
    if (!chi_.allFinite()) return fail(UkfStatus::kNonFinite);
    State x = chi_ * weights_.mean;
    StateSigmaPoints d = chi_.colwise() - x;
    SquareRoot<N> s;
    if (!unscentedSqrtCovariance<N, N>(weights_, d, sq_, s)) return fail(UkfStatus::kNotPositiveDefinite);
    x_ = x;
    s_ = s;
    return UkfStatus::kOk;
  }

  /// Measurement update [MW01 eqs. 21-29]. Real-time safe.
  template <class H>
  [[nodiscard]] UkfStatus update(H&& h, const Measurement& z) noexcept {
    sigmaPoints<N>(weights_, x_, s_, chi_);
    for (int i = 0; i < kSigmaPoints; ++i) zeta_.col(i) = h(State(chi_.col(i)));
    if (!zeta_.allFinite() || !z.allFinite()) return fail(UkfStatus::kNonFinite);
    const Measurement z_hat = zeta_ * weights_.mean;
    const MeasurementSigmaPoints dz = zeta_.colwise() - z_hat;
    if (!unscentedSqrtCovariance<M, N>(weights_, dz, sr_, sz_)) return fail(UkfStatus::kNotPositiveDefinite);
    const StateSigmaPoints dx = chi_.colwise() - x_;
    Eigen::Matrix<double, N, M> pxz = dx * weights_.covariance.asDiagonal() * dz.transpose();
    // K = P_xz (S_z S_zᵀ)⁻¹ by two triangular solves [MW01 eq. 27]: Kᵀ = S_z⁻ᵀ (S_z⁻¹ P_xzᵀ).
    Eigen::Matrix<double, M, N> kt = pxz.transpose();
    sz_.template triangularView<Eigen::Lower>().solveInPlace(kt);
    sz_.transpose().template triangularView<Eigen::Upper>().solveInPlace(kt);
    gain_ = kt.transpose();
    innovation_ = z - z_hat;
    State x = x_ + gain_ * innovation_;
    const Eigen::Matrix<double, N, M> u = gain_ * sz_;
    SquareRoot<N> s = s_;
    for (int j = 0; j < M; ++j) {
      if (!choleskyRankOne<N>(s, u.col(j), -1.0)) return fail(UkfStatus::kNotPositiveDefinite);
    }
    if (!x.allFinite()) return fail(UkfStatus::kNonFinite);
    x_ = x;
    s_ = s;
    return UkfStatus::kOk;
  }

  /// Overwrite one state component (state projection onto a constraint, e.g. a bounded force). Real-time
  /// safe.
  void setStateComponent(int i, double value) noexcept { x_(i) = value; }

  [[nodiscard]] const State& state() const { return x_; }
  [[nodiscard]] const SquareRoot<N>& sqrtCovariance() const { return s_; }
  [[nodiscard]] Covariance<N> covariance() const { return s_ * s_.transpose(); }
  [[nodiscard]] double variance(int i) const { return s_.row(i).squaredNorm(); }
  [[nodiscard]] const Measurement& innovation() const { return innovation_; }
  /// Lower factor of the innovation covariance of the last update().
  [[nodiscard]] const SquareRoot<M>& sqrtInnovationCovariance() const { return sz_; }
  [[nodiscard]] const Eigen::Matrix<double, N, M>& gain() const { return gain_; }
  [[nodiscard]] const UnscentedWeights<N>& weights() const { return weights_; }
  [[nodiscard]] const UnscentedParams& params() const { return params_; }
  /// Steps that failed and re-initialised the filter since construction.
  [[nodiscard]] std::uint64_t failures() const { return failures_; }

 private:
  template <int K>
  [[nodiscard]] static bool lowerFactor(const Covariance<K>& p, SquareRoot<K>& s) {
    if (!p.allFinite() || !p.isApprox(p.transpose(), 1e-12)) return false;
    Eigen::LLT<Covariance<K>> llt(p);
    if (llt.info() != Eigen::Success) return false;
    s = llt.matrixL();
    return s.diagonal().minCoeff() > 0.0;
  }

  UkfStatus fail(UkfStatus why) noexcept {
    x_ = x_init_;
    s_ = s_init_;
    ++failures_;
    return why;
  }

  UnscentedParams params_{};
  UnscentedWeights<N> weights_ = [] {
    UnscentedWeights<N> w;
    (void)w.compute(UnscentedParams{});
    return w;
  }();
  State x_ = State::Zero();
  SquareRoot<N> s_ = SquareRoot<N>::Identity();
  State x_init_ = State::Zero();
  SquareRoot<N> s_init_ = SquareRoot<N>::Identity();
  SquareRoot<N> sq_ = SquareRoot<N>::Zero();      ///< √Q, lower
  SquareRoot<M> sr_ = SquareRoot<M>::Identity();  ///< √R, lower
  StateSigmaPoints chi_ = StateSigmaPoints::Zero();
  MeasurementSigmaPoints zeta_ = MeasurementSigmaPoints::Zero();
  SquareRoot<M> sz_ = SquareRoot<M>::Identity();
  Eigen::Matrix<double, N, M> gain_ = Eigen::Matrix<double, N, M>::Zero();
  Measurement innovation_ = Measurement::Zero();
  std::uint64_t failures_ = 0;
};

}  // namespace gripforce::est
