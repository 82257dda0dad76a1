// SPDX-License-Identifier: MIT
#pragma once
// The squared-exponential (SE-ARD) kernel of GP2/GP3 and the standardisation it works in, defined once:
// training (estimators/gp_train.cpp), the model-file check (gp_model_format.cpp) and the run-time predictor
// (gp_predictor.cpp, whose sigma-point means also serve GP2UKF/GP3UKF) all evaluate it through this header.
//
// clang-format off
//   standardised input   x_s,d = (x_d − μ_d) / s_d,   target  y_s = (y − μ_y) / s_y   (population mean and SD)
//   scaled input         z_d   = (x_d − μ_d) / (s_d ℓ_d)          (standardised and length-scaled)
//   kernel               k(x, x') = σ_f² exp(−½ r²),   r² = Σ_d (x_s,d − x'_s,d)² / ℓ_d² = |z − z'|²
//                        (RA-L 2017 Eq. 6; GPML Eq. 5.1 with M = diag(ℓ)⁻²); K adds σ_n² on its diagonal.
// clang-format on
//
// r² has two evaluation orders, equal up to rounding. Run time: |z − z'|² from scaled inputs, because the z
// of every training point is computed once at load and a prediction then costs D subtractions per point.
// Training: Σ Δ_d²·ℓ_d⁻² from standardised inputs, because ℓ changes at every optimiser step and the LML
// gradient needs each term Δ_d²/ℓ_d² on its own. Models are trained in the second order and predicted in the
// first; tests/gp_kernel_test.cpp bounds the difference.
//
// Everything here but computeStandardisation is real-time safe: no allocation, no exceptions.
#include <cmath>
#include <cstddef>
#include <vector>

#include "estimators/gp_model.hpp"

namespace gripforce::est {

/// The −½ of exp(−½ r²).
inline constexpr double kSeExponent = -0.5;

// ---- standardisation -----------------------------------------------------------------------------------

/// Population mean and standard deviation of N×D row-major inputs and N targets (ddof = 0, as
/// scikit-learn's normalize_y); a constant input or target gets scale 1, so it standardises to 0. Allocates
/// nothing; called by training, never on the real-time path.
[[nodiscard]] GpStandardisation computeStandardisation(const std::vector<double>& inputs,
                                                       const std::vector<double>& targets, std::size_t dims);

/// x_s,d = (x − μ_d) / s_d of input d.
[[nodiscard]] inline double standardisedInput(double x, const GpStandardisation& s, std::size_t d) noexcept {
  return (x - s.input_mean[d]) / s.input_scale[d];
}

/// y_s = (y − μ_y) / s_y.
[[nodiscard]] inline double standardisedTarget(double y_n, const GpStandardisation& s) noexcept {
  return (y_n - s.output_mean_n) / s.output_scale_n;
}

/// 1 / (s_d ℓ_d), the factor of the scaled input z_d = (x_d − μ_d) · scaledInputFactor.
[[nodiscard]] inline double scaledInputFactor(const GpStandardisation& s, const GpHyper& h,
                                              std::size_t d) noexcept {
  return 1.0 / (s.input_scale[d] * h.length_scale[d]);
}

/// z = (x − μ) · factor (factor from scaledInputFactor).
[[nodiscard]] inline double scaledInput(double x, double mean, double factor) noexcept {
  return (x - mean) * factor;
}

// ---- the kernel ----------------------------------------------------------------------------------------

/// exp(−½ r²): the kernel without σ_f² (the correlation of two function values).
[[nodiscard]] inline double seCorrelation(double r2) noexcept { return std::exp(kSeExponent * r2); }

/// k = σ_f² exp(−½ r²).
[[nodiscard]] inline double seKernel(double r2, double signal_var) noexcept {
  return signal_var * seCorrelation(r2);
}

/// r² = |z_a − z_b|² of two scaled inputs, d entries each `stride` apart (run time's order).
[[nodiscard]] inline double seScaledSquaredDistance(const double* za, const double* zb, std::size_t d,
                                                    std::size_t stride_a = 1,
                                                    std::size_t stride_b = 1) noexcept {
  double r2 = 0.0;
  for (std::size_t c = 0; c < d; ++c) {
    const double dz = za[c * stride_a] - zb[c * stride_b];
    r2 += dz * dz;
  }
  return r2;
}

/// ℓ⁻², the weight of one input in training's order of r².
[[nodiscard]] inline double inverseSquaredLength(double length_scale) noexcept {
  return 1.0 / (length_scale * length_scale);
}

/// Δ²·ℓ⁻²: one input's term of r² from a difference Δ of standardised inputs.
[[nodiscard]] inline double seDistanceTerm(double dx_s, double inv_l2) noexcept {
  return dx_s * dx_s * inv_l2;
}

/// r² = Σ_d Δ_d²·ℓ_d⁻² of two standardised inputs, d entries each `stride` apart (training's order;
/// inv_l2 from inverseSquaredLength).
[[nodiscard]] inline double seStandardisedSquaredDistance(const double* xa_s, const double* xb_s,
                                                          std::size_t d, std::size_t stride,
                                                          const double* inv_l2) noexcept {
  double r2 = 0.0;
  for (std::size_t c = 0; c < d; ++c) r2 += seDistanceTerm(xa_s[c * stride] - xb_s[c * stride], inv_l2[c]);
  return r2;
}

// ---- many correlations at once (training's kernel matrix) ---------------------------------------------

/// v_i ← seCorrelation(v_i) = exp(−½ v_i) in place for n squared distances r² ≥ 0: the AVX2 + FMA polynomial
/// exp of seKernelRowAvx2 where cpuHasAvx2Fma() (≈ 1 ulp, the same formula for every element, a remainder of
/// fewer than 4 included), else seCorrelation per element. Training builds K(X, X) column by column with it.
void seCorrelations(double* r2_to_e, std::size_t n) noexcept;

// ---- one kernel row against all training points (the predictor's O(N·D) part) --------------------------

/// k_i = seKernel(|zq − z_i|², σ_f²) for np points stored dim-major (z[c·np + i], scaled inputs; np a
/// multiple of 4) into k[0..np), returning Σ_i k_i α_i (GPML Alg. 2.1 line 4 before the de-standardisation).
using SeKernelRowFn = double (*)(const double* z, std::size_t np, std::size_t d, const double* zq,
                                 double signal_var, const double* alpha, double* k) noexcept;

/// Portable row: exactly seKernel(seScaledSquaredDistance(zq, z_i), σ_f²) per point, summed in order.
double seKernelRowGeneric(const double* z, std::size_t np, std::size_t d, const double* zq, double signal_var,
                          const double* alpha, double* k) noexcept;

/// The same row with AVX2 + FMA, four points per step: r² by fused multiply-adds and exp(−½ r²) by a
/// degree-12 polynomial (≈ 1 ulp), so it differs from seKernelRowGeneric by rounding only
/// (tests/gp_kernel_test.cpp states the bound). Call only where cpuHasAvx2Fma().
double seKernelRowAvx2(const double* z, std::size_t np, std::size_t d, const double* zq, double signal_var,
                       const double* alpha, double* k) noexcept;

/// The same row over the first `count` points only (count ≤ np, a multiple of 4; np stays the dimension
/// stride of z): what a triangle of K needs (the model loader's factor check).
using SeKernelRowPrefixFn = double (*)(const double* z, std::size_t np, std::size_t count, std::size_t d,
                                       const double* zq, double signal_var, const double* alpha,
                                       double* k) noexcept;
double seKernelRowPrefixGeneric(const double* z, std::size_t np, std::size_t count, std::size_t d,
                                const double* zq, double signal_var, const double* alpha, double* k) noexcept;
double seKernelRowPrefixAvx2(const double* z, std::size_t np, std::size_t count, std::size_t d,
                             const double* zq, double signal_var, const double* alpha, double* k) noexcept;

/// Whether this CPU runs AVX2 and FMA (determined once).
[[nodiscard]] bool cpuHasAvx2Fma() noexcept;

/// The row kernel the predictor uses on this CPU: seKernelRowAvx2 where it runs, else seKernelRowGeneric.
[[nodiscard]] SeKernelRowFn seKernelRow() noexcept;
/// The prefix row kernel of this CPU (as seKernelRow()).
[[nodiscard]] SeKernelRowPrefixFn seKernelRowPrefix() noexcept;

}  // namespace gripforce::est
