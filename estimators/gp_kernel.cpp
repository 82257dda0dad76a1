// SPDX-License-Identifier: MIT
#include "estimators/gp_kernel.hpp"

#include <immintrin.h>

namespace gripforce::est {
namespace {

__attribute__((target("avx2,fma"))) double hsum(__m256d v) noexcept {
  const __m128d lo = _mm256_castpd256_pd128(v);
  const __m128d hi = _mm256_extractf128_pd(v, 1);
  const __m128d s = _mm_add_pd(lo, hi);
  return _mm_cvtsd_f64(_mm_add_sd(s, _mm_unpackhi_pd(s, s)));
}

/// exp(x) for x ≤ 0 to ~1 ulp: x = n ln2 + r, |r| ≤ ½ln2 (Cody–Waite split of ln2), e^r by its degree-12
/// Taylor polynomial (truncation (½ln2)¹³/13! ≈ 1.7e-16 relative), times 2ⁿ built in the exponent bits.
/// Arguments below −700 are clamped (e^−700 ≈ 1e−304: a kernel value that adds nothing to any sum).
__attribute__((target("avx2,fma"))) __m256d expNonPositive(__m256d x) noexcept {
  x = _mm256_max_pd(x, _mm256_set1_pd(-700.0));
  const __m256d n = _mm256_round_pd(_mm256_mul_pd(x, _mm256_set1_pd(1.4426950408889634)),
                                    _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m256d r = _mm256_fnmadd_pd(n, _mm256_set1_pd(6.93145751953125e-1), x);
  r = _mm256_fnmadd_pd(n, _mm256_set1_pd(1.42860682030941723212e-6), r);
  constexpr double kInvFact[13] = {
      1.0,        1.0,         1.0 / 2,      1.0 / 6,       1.0 / 24,       1.0 / 120,      1.0 / 720,
      1.0 / 5040, 1.0 / 40320, 1.0 / 362880, 1.0 / 3628800, 1.0 / 39916800, 1.0 / 479001600};
  __m256d p = _mm256_set1_pd(kInvFact[12]);
  for (int k = 11; k >= 0; --k) p = _mm256_fmadd_pd(p, r, _mm256_set1_pd(kInvFact[k]));
  // 2ⁿ: (n + 1023) in the exponent field; n + 1023 ∈ [13, 1023] after the clamp, so it is a normal number.
  const __m256d biased =
      _mm256_add_pd(n, _mm256_set1_pd(1023.0 + 6755399441055744.0));  // 1.5·2⁵²: integer in low bits
  const __m256i bits = _mm256_slli_epi64(_mm256_castpd_si256(biased), 52);
  return _mm256_mul_pd(p, _mm256_castsi256_pd(bits));
}

bool detectAvx2Fma() noexcept {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}

}  // namespace

GpStandardisation computeStandardisation(const std::vector<double>& inputs,
                                         const std::vector<double>& targets, std::size_t dims) {
  GpStandardisation s;
  const std::size_t n = targets.size();
  auto meanSd = [n](auto&& at, double& mean, double& scale) {
    double m = 0.0;
    for (std::size_t i = 0; i < n; ++i) m += at(i);
    m /= static_cast<double>(n);
    double v = 0.0;
    for (std::size_t i = 0; i < n; ++i) v += (at(i) - m) * (at(i) - m);
    const double sd = std::sqrt(v / static_cast<double>(n));
    mean = m;
    scale = sd > 0.0 ? sd : 1.0;
  };
  for (std::size_t k = 0; k < dims; ++k)
    meanSd([&](std::size_t i) { return inputs[i * dims + k]; }, s.input_mean[k], s.input_scale[k]);
  meanSd([&](std::size_t i) { return targets[i]; }, s.output_mean_n, s.output_scale_n);
  return s;
}

double seKernelRowPrefixGeneric(const double* z, std::size_t np, std::size_t count, std::size_t d,
                                const double* zq, double signal_var, const double* alpha,
                                double* k) noexcept {
  double mean = 0.0;
  for (std::size_t i = 0; i < count; ++i) {
    k[i] = seKernel(seScaledSquaredDistance(zq, z + i, d, 1, np), signal_var);
    mean += k[i] * alpha[i];
  }
  return mean;
}

double seKernelRowGeneric(const double* z, std::size_t np, std::size_t d, const double* zq, double signal_var,
                          const double* alpha, double* k) noexcept {
  return seKernelRowPrefixGeneric(z, np, np, d, zq, signal_var, alpha, k);
}

__attribute__((target("avx2,fma"))) double seKernelRowPrefixAvx2(const double* z, std::size_t np,
                                                                 std::size_t count, std::size_t d,
                                                                 const double* zq, double signal_var,
                                                                 const double* alpha, double* k) noexcept {
  const __m256d vsf2 = _mm256_set1_pd(signal_var);
  const __m256d exponent = _mm256_set1_pd(kSeExponent);
  __m256d mean = _mm256_setzero_pd();
  for (std::size_t i = 0; i < count; i += 4) {
    __m256d r2 = _mm256_setzero_pd();  // seScaledSquaredDistance, four points at a time
    for (std::size_t c = 0; c < d; ++c) {
      const __m256d dz = _mm256_sub_pd(_mm256_set1_pd(zq[c]), _mm256_loadu_pd(z + c * np + i));
      r2 = _mm256_fmadd_pd(dz, dz, r2);
    }
    const __m256d ki = _mm256_mul_pd(vsf2, expNonPositive(_mm256_mul_pd(exponent, r2)));  // seKernel
    _mm256_storeu_pd(k + i, ki);
    mean = _mm256_fmadd_pd(ki, _mm256_loadu_pd(alpha + i), mean);
  }
  return hsum(mean);
}

__attribute__((target("avx2,fma"))) double seKernelRowAvx2(const double* z, std::size_t np, std::size_t d,
                                                           const double* zq, double signal_var,
                                                           const double* alpha, double* k) noexcept {
  return seKernelRowPrefixAvx2(z, np, np, d, zq, signal_var, alpha, k);
}

namespace {

__attribute__((target("avx2,fma"))) void seCorrelationsAvx2(double* v, std::size_t n) noexcept {
  const __m256d exponent = _mm256_set1_pd(kSeExponent);
  std::size_t i = 0;
  for (; i + 4 <= n; i += 4)
    _mm256_storeu_pd(v + i, expNonPositive(_mm256_mul_pd(exponent, _mm256_loadu_pd(v + i))));
  if (i == n) return;
  alignas(32) double tail[4] = {0.0, 0.0, 0.0, 0.0};  // the last 1..3 by the same polynomial
  for (std::size_t t = 0; i + t < n; ++t) tail[t] = v[i + t];
  _mm256_store_pd(tail, expNonPositive(_mm256_mul_pd(exponent, _mm256_load_pd(tail))));
  for (std::size_t t = 0; i + t < n; ++t) v[i + t] = tail[t];
}

}  // namespace

void seCorrelations(double* r2_to_e, std::size_t n) noexcept {
  if (cpuHasAvx2Fma()) {
    seCorrelationsAvx2(r2_to_e, n);
    return;
  }
  for (std::size_t i = 0; i < n; ++i) r2_to_e[i] = seCorrelation(r2_to_e[i]);
}

bool cpuHasAvx2Fma() noexcept {
  static const bool have = detectAvx2Fma();
  return have;
}

SeKernelRowFn seKernelRow() noexcept { return cpuHasAvx2Fma() ? seKernelRowAvx2 : seKernelRowGeneric; }

SeKernelRowPrefixFn seKernelRowPrefix() noexcept {
  return cpuHasAvx2Fma() ? seKernelRowPrefixAvx2 : seKernelRowPrefixGeneric;
}

}  // namespace gripforce::est
