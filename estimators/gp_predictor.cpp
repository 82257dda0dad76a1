// SPDX-License-Identifier: MIT
#include "estimators/gp_predictor.hpp"

#include <immintrin.h>

#include <algorithm>
#include <cmath>

namespace gripforce::est {
namespace {

/// Rows of the packed factor are padded to this many elements so the dot kernels never need a tail loop.
constexpr std::size_t kPad = 8;
constexpr std::size_t padded(std::size_t n) { return (n + kPad - 1) / kPad * kPad; }

// Dot products over padded rows (n a multiple of kPad). Four independent accumulators break the add
// dependency chain; the AVX2+FMA versions are chosen at load when the CPU has them (x86-64 baseline has SSE2
// only, and the project builds for the baseline).
double dotF64Generic(const double* a, const double* b, std::size_t n) noexcept {
  double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
  for (std::size_t i = 0; i < n; i += 4) {
    s0 += a[i] * b[i];
    s1 += a[i + 1] * b[i + 1];
    s2 += a[i + 2] * b[i + 2];
    s3 += a[i + 3] * b[i + 3];
  }
  return (s0 + s1) + (s2 + s3);
}

double dotF32Generic(const float* a, const double* b, std::size_t n) noexcept {
  double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
  for (std::size_t i = 0; i < n; i += 4) {
    s0 += static_cast<double>(a[i]) * b[i];
    s1 += static_cast<double>(a[i + 1]) * b[i + 1];
    s2 += static_cast<double>(a[i + 2]) * b[i + 2];
    s3 += static_cast<double>(a[i + 3]) * b[i + 3];
  }
  return (s0 + s1) + (s2 + s3);
}

__attribute__((target("avx2,fma"))) double hsum(__m256d v) noexcept {
  const __m128d lo = _mm256_castpd256_pd128(v);
  const __m128d hi = _mm256_extractf128_pd(v, 1);
  const __m128d s = _mm_add_pd(lo, hi);
  return _mm_cvtsd_f64(_mm_add_sd(s, _mm_unpackhi_pd(s, s)));
}

__attribute__((target("avx2,fma"))) double dotF64Avx2(const double* a, const double* b, std::size_t n) noexcept {
  __m256d s0 = _mm256_setzero_pd(), s1 = _mm256_setzero_pd();
  for (std::size_t i = 0; i < n; i += 8) {
    s0 = _mm256_fmadd_pd(_mm256_loadu_pd(a + i), _mm256_loadu_pd(b + i), s0);
    s1 = _mm256_fmadd_pd(_mm256_loadu_pd(a + i + 4), _mm256_loadu_pd(b + i + 4), s1);
  }
  return hsum(_mm256_add_pd(s0, s1));
}

__attribute__((target("avx2,fma"))) double dotF32Avx2(const float* a, const double* b, std::size_t n) noexcept {
  __m256d s0 = _mm256_setzero_pd(), s1 = _mm256_setzero_pd();
  for (std::size_t i = 0; i < n; i += 8) {
    const __m256 af = _mm256_loadu_ps(a + i);
    s0 = _mm256_fmadd_pd(_mm256_cvtps_pd(_mm256_castps256_ps128(af)), _mm256_loadu_pd(b + i), s0);
    s1 = _mm256_fmadd_pd(_mm256_cvtps_pd(_mm256_extractf128_ps(af, 1)), _mm256_loadu_pd(b + i + 4), s1);
  }
  return hsum(_mm256_add_pd(s0, s1));
}

using DotF64 = double (*)(const double*, const double*, std::size_t) noexcept;
using DotF32 = double (*)(const float*, const double*, std::size_t) noexcept;

bool haveAvx2() {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}
const bool kAvx2 = haveAvx2();
const DotF64 kDotF64 = kAvx2 ? dotF64Avx2 : dotF64Generic;
const DotF32 kDotF32 = kAvx2 ? dotF32Avx2 : dotF32Generic;

bool fail(std::string& error, const char* what) {
  error = what;
  return false;
}

bool allFinite(const std::vector<double>& v) {
  return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
}

}  // namespace

bool GpJawPredictor::load(const GpJawModel& m, GpVarianceMode mode, std::string& error) {
  n_ = 0;
  const std::size_t n = m.size();
  const std::size_t d = m.dims;
  if (d < 1 || d > kGpMaxDims) return fail(error, "input dimension outside 1..4");
  if (n < 1 || n > kGpMaxPoints) return fail(error, "number of training points outside 1..kGpMaxPoints");
  if (m.inputs.size() != n * d || m.alpha.size() != n || m.chol.size() != n * (n + 1) / 2)
    return fail(error, "array sizes do not match N and D");
  if (!allFinite(m.inputs) || !allFinite(m.alpha) || !allFinite(m.chol) || !allFinite(m.targets))
    return fail(error, "non-finite number in the training arrays");
  const GpHyper& h = m.hyper;
  auto positive = [](double x) { return std::isfinite(x) && x > 0.0; };
  if (!positive(h.signal_sd) || !positive(h.noise_sd) || !positive(m.norm.output_scale_n) ||
      !std::isfinite(m.norm.output_mean_n))
    return fail(error, "hyperparameter or output scale not positive and finite");
  if (!std::isfinite(m.range_margin) || m.range_margin < 0.0 || !std::isfinite(m.ood_latent_sd_n) ||
      m.ood_latent_sd_n < 0.0)
    return fail(error, "OOD margin or threshold negative or non-finite");
  for (std::size_t k = 0; k < d; ++k) {
    if (!positive(h.length_scale[k]) || !positive(m.norm.input_scale[k]) || !std::isfinite(m.norm.input_mean[k]))
      return fail(error, "length scale or input scale not positive and finite");
    if (!std::isfinite(m.range_min[k]) || !std::isfinite(m.range_max[k]) || m.range_min[k] > m.range_max[k])
      return fail(error, "training range not finite or min > max");
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (!(m.chol[i * (i + 1) / 2 + i] > 0.0)) return fail(error, "Cholesky factor has a non-positive diagonal");
  }

  d_ = d;
  mode_ = mode;
  shift_.fill(0.0);
  scale_.fill(0.0);
  for (std::size_t k = 0; k < d; ++k) {
    shift_[k] = m.norm.input_mean[k];
    scale_[k] = 1.0 / (m.norm.input_scale[k] * h.length_scale[k]);
    double width = m.range_max[k] - m.range_min[k];
    if (width <= 0.0) width = m.norm.input_scale[k];
    lo_[k] = m.range_min[k] - m.range_margin * width;
    hi_[k] = m.range_max[k] + m.range_margin * width;
  }
  sf2_ = h.signal_sd * h.signal_sd;
  sn2_ = h.noise_sd * h.noise_sd;
  y_mean_n_ = m.norm.output_mean_n;
  y_scale_n_ = m.norm.output_scale_n;
  ood_sd_n_ = m.ood_latent_sd_n;

  z_.assign(n * d, 0.0);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t k = 0; k < d; ++k) z_[i * d + k] = (m.inputs[i * d + k] - shift_[k]) * scale_[k];
  alpha_ = m.alpha;
  k_.assign(padded(n), 0.0);
  v_.assign(padded(n), 0.0);
  row_.assign(n + 1, 0);
  l_off_.clear();
  l_diag_.clear();
  linv_f32_.clear();
  var_bound_n2_ = 0.0;
  auto lAt = [&](std::size_t i, std::size_t j) { return m.chol[i * (i + 1) / 2 + j]; };
  if (mode == GpVarianceMode::kExact) {
    for (std::size_t i = 0; i < n; ++i) row_[i + 1] = row_[i] + padded(i);
    l_off_.assign(row_[n], 0.0);
    l_diag_.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      for (std::size_t j = 0; j < i; ++j) l_off_[row_[i] + j] = lAt(i, j);
      l_diag_[i] = lAt(i, i);  // divided by, not multiplied: the exact path keeps the solve's rounding
    }
  } else {
    // L⁻¹ column by column (forward substitution of the unit vectors), in float64, then rounded to float32.
    std::vector<double> inv(n * (n + 1) / 2, 0.0);
    auto invAt = [&](std::size_t i, std::size_t j) -> double& { return inv[i * (i + 1) / 2 + j]; };
    for (std::size_t j = 0; j < n; ++j) {
      invAt(j, j) = 1.0 / lAt(j, j);
      for (std::size_t i = j + 1; i < n; ++i) {
        double s = 0.0;
        for (std::size_t t = j; t < i; ++t) s += lAt(i, t) * invAt(t, j);
        invAt(i, j) = -s / lAt(i, i);
      }
    }
    for (std::size_t i = 0; i < n; ++i) row_[i + 1] = row_[i] + padded(i + 1);
    linv_f32_.assign(row_[n], 0.0f);
    // ε_i = u·σ_f²·Σ_j |(L⁻¹)_ij| with u = 2⁻²³: float32 rounding of L⁻¹ (2⁻²⁴) doubled to cover the
    // float64 errors of L⁻¹ itself and of the accumulation.
    double eps2 = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      double abs_row = 0.0;
      for (std::size_t j = 0; j <= i; ++j) {
        linv_f32_[row_[i] + j] = static_cast<float>(invAt(i, j));
        abs_row += std::fabs(invAt(i, j));
      }
      const double eps_i = std::ldexp(1.0, -23) * sf2_ * abs_row;
      eps2 += eps_i * eps_i;
    }
    if (!std::isfinite(eps2)) return fail(error, "float32 inverse factor overflows");
    const double eps = std::sqrt(eps2);
    var_bound_n2_ = (2.0 * std::sqrt(sf2_) * eps + eps2) * y_scale_n_ * y_scale_n_;
  }
  n_ = n;
  return true;
}

std::size_t GpJawPredictor::factorBytes() const {
  return mode_ == GpVarianceMode::kExact ? l_off_.size() * sizeof(double) + l_diag_.size() * sizeof(double)
                                         : linv_f32_.size() * sizeof(float);
}

void GpJawPredictor::predict(const GpVector& x_raw, GpPrediction& out) noexcept {
  const std::size_t n = n_;
  const std::size_t d = d_;
  GpVector z{};
  bool out_of_range = false;
  for (std::size_t k = 0; k < d; ++k) {
    // A NaN input fails both comparisons' negation below and is reported out of range.
    if (!(x_raw[k] >= lo_[k] && x_raw[k] <= hi_[k])) out_of_range = true;
    z[k] = (x_raw[k] - shift_[k]) * scale_[k];
  }
  // k*_i and the mean k*ᵀα (Alg. 2.1 line 4).
  double mean_s = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double* zi = &z_[i * d];
    double r2 = 0.0;
    for (std::size_t k = 0; k < d; ++k) {
      const double dz = z[k] - zi[k];
      r2 += dz * dz;
    }
    const double ki = sf2_ * std::exp(-0.5 * r2);
    k_[i] = ki;
    mean_s += ki * alpha_[i];
  }
  // vᵀv with v = L⁻¹k* (line 5).
  double vtv = 0.0;
  if (mode_ == GpVarianceMode::kExact) {
    std::fill(v_.begin(), v_.end(), 0.0);  // entries j ≥ i are read as zero by row i's padded dot
    const double* l = l_off_.data();
    double* v = v_.data();
    for (std::size_t i = 0; i < n; ++i) {
      const double vi = (k_[i] - kDotF64(l + row_[i], v, padded(i))) / l_diag_[i];
      v[i] = vi;
      vtv += vi * vi;
    }
  } else {
    const float* l = linv_f32_.data();
    const double* k = k_.data();
    for (std::size_t i = 0; i < n; ++i) {
      const double vi = kDotF32(l + row_[i], k, padded(i + 1));
      vtv += vi * vi;
    }
  }
  const double var_s = std::max(0.0, sf2_ - vtv);  // line 6, clamped: rounding can make it negative
  out.mean_n = y_mean_n_ + y_scale_n_ * mean_s;
  out.latent_sd_n = y_scale_n_ * std::sqrt(var_s);
  out.sigma_n = y_scale_n_ * std::sqrt(var_s + sn2_);
  out.out_of_range = out_of_range;
  out.out_of_distribution = out_of_range || out.latent_sd_n > ood_sd_n_;
}

}  // namespace gripforce::est
