// SPDX-License-Identifier: MIT
#include "estimators/gp_predictor.hpp"

#include <immintrin.h>

#include <Eigen/Dense>
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <random>

#include "estimators/gp_kernel.hpp"

namespace gripforce::est {
namespace {

/// Rows of the packed factor (and the point arrays) are padded to this many elements so the SIMD kernels
/// never need a scalar tail.
constexpr std::size_t kPad = 8;
constexpr std::size_t padded(std::size_t n) { return (n + kPad - 1) / kPad * kPad; }

// ---- portable kernels (x86-64 baseline; also the reference for the AVX2 ones)
// --------------------------------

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

double dotF32Generic(const float* a, const float* b, std::size_t n) noexcept {
  double s = 0.0;
  for (std::size_t i = 0; i < n; ++i) s += static_cast<double>(a[i]) * static_cast<double>(b[i]);
  return s;
}

// ---- AVX2 + FMA kernels, chosen at load time when the CPU has them
// -------------------------------------------

__attribute__((target("avx2,fma"))) double hsum(__m256d v) noexcept {
  const __m128d lo = _mm256_castpd256_pd128(v);
  const __m128d hi = _mm256_extractf128_pd(v, 1);
  const __m128d s = _mm_add_pd(lo, hi);
  return _mm_cvtsd_f64(_mm_add_sd(s, _mm_unpackhi_pd(s, s)));
}

/// Terms a float32 lane of dot4F32Avx2 accumulates for a row of n.
constexpr std::size_t kF32SumTerms(std::size_t n) { return n / 16 + 2; }

/// Eight dots of length n (a multiple of 4) of rows r[0..7] with the same vector b: b is loaded once for all
/// eight rows and the eight accumulators are independent chains.
__attribute__((target("avx2,fma"))) void dot8F64Avx2(const double* const* r, const double* b, std::size_t n,
                                                     double* out) noexcept {
  __m256d s[8];
#pragma GCC unroll 8
  for (auto& x : s) x = _mm256_setzero_pd();
  for (std::size_t i = 0; i < n; i += 4) {
    const __m256d bi = _mm256_loadu_pd(b + i);
#pragma GCC unroll 8
    for (int k = 0; k < 8; ++k) s[k] = _mm256_fmadd_pd(_mm256_loadu_pd(r[k] + i), bi, s[k]);
  }
  for (int k = 0; k < 8; ++k) out[k] = hsum(s[k]);
}

/// Four float32 dots of length n (a multiple of 8... 16 in the main loop) sharing b, two accumulators per
/// row: each lane sums at most n/16 + 1 products before the float64 reduction (kF32SumTerms).
__attribute__((target("avx2,fma"))) void dot4F32Avx2(const float* const* r, const float* b, std::size_t n,
                                                     double* out) noexcept {
  __m256 s[8];
#pragma GCC unroll 8
  for (auto& x : s) x = _mm256_setzero_ps();
  std::size_t i = 0;
  for (; i + 16 <= n; i += 16) {
    const __m256 b0 = _mm256_loadu_ps(b + i);
    const __m256 b1 = _mm256_loadu_ps(b + i + 8);
#pragma GCC unroll 4
    for (int k = 0; k < 4; ++k) {
      s[2 * k] = _mm256_fmadd_ps(_mm256_loadu_ps(r[k] + i), b0, s[2 * k]);
      s[2 * k + 1] = _mm256_fmadd_ps(_mm256_loadu_ps(r[k] + i + 8), b1, s[2 * k + 1]);
    }
  }
  if (i < n) {
    const __m256 b0 = _mm256_loadu_ps(b + i);
#pragma GCC unroll 4
    for (int k = 0; k < 4; ++k) s[2 * k] = _mm256_fmadd_ps(_mm256_loadu_ps(r[k] + i), b0, s[2 * k]);
  }
  for (int k = 0; k < 4; ++k) {
    const __m256d lo = _mm256_add_pd(_mm256_cvtps_pd(_mm256_castps256_ps128(s[2 * k])),
                                     _mm256_cvtps_pd(_mm256_extractf128_ps(s[2 * k], 1)));
    const __m256d hi = _mm256_add_pd(_mm256_cvtps_pd(_mm256_castps256_ps128(s[2 * k + 1])),
                                     _mm256_cvtps_pd(_mm256_extractf128_ps(s[2 * k + 1], 1)));
    out[k] = hsum(_mm256_add_pd(lo, hi));
  }
}

void dot8F64Generic(const double* const* r, const double* b, std::size_t n, double* out) noexcept {
  for (int k = 0; k < 8; ++k) out[k] = dotF64Generic(r[k], b, n);
}

void dot4F32Generic(const float* const* r, const float* b, std::size_t n, double* out) noexcept {
  for (int k = 0; k < 4; ++k) out[k] = dotF32Generic(r[k], b, n);
}

const bool kAvx2 = cpuHasAvx2Fma();
using Dot8F64 = void (*)(const double* const*, const double*, std::size_t, double*) noexcept;
using Dot4F32 = void (*)(const float* const*, const float*, std::size_t, double*) noexcept;
const Dot8F64 kDot8F64 = kAvx2 ? dot8F64Avx2 : dot8F64Generic;
const Dot4F32 kDot4F32 = kAvx2 ? dot4F32Avx2 : dot4F32Generic;
const SeKernelRowFn kKernelRow = seKernelRow();

bool fail(std::string& error, const std::string& what) {
  error = what;
  return false;
}

bool allFinite(const std::vector<double>& v) {
  return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
}

/// The packed factor as a dense lower-triangular matrix, for Eigen's blocked triangular solves (load only).
Eigen::MatrixXd denseFactor(const GpJawModel& m) {
  const std::size_t n = m.size();
  Eigen::MatrixXd l = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(n));
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = 0; j <= i; ++j)
      l(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = m.chol[i * (i + 1) / 2 + j];
  return l;
}

/// A seed that depends on the model's numbers, so every load of one model checks the same points.
std::uint64_t modelSeed(const GpJawModel& m) {
  std::uint64_t h = 0x9E3779B97F4A7C15ull ^ m.size();
  for (double a : m.alpha) h = (h ^ std::bit_cast<std::uint64_t>(a)) * 0x100000001B3ull;
  return h;
}

/// Check points (raw inputs): `train` training inputs at an even stride, then `box` uniform random points in
/// [lo, hi] drawn from a generator seeded by the model (deterministic per model).
std::vector<GpVector> checkPoints(const GpJawModel& m, const GpVector& lo, const GpVector& hi,
                                  std::size_t train, std::size_t box) {
  const std::size_t n = m.size();
  const std::size_t d = m.dims;
  std::vector<GpVector> pts;
  const std::size_t t = std::min(train, n);
  for (std::size_t s = 0; s < t; ++s) {
    const std::size_t p = s * n / t;
    GpVector x{};
    for (std::size_t c = 0; c < d; ++c) x[c] = m.inputs[p * d + c];
    pts.push_back(x);
  }
  std::mt19937_64 rng(modelSeed(m));
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  for (std::size_t s = 0; s < box; ++s) {
    GpVector x{};
    for (std::size_t c = 0; c < d; ++c) x[c] = lo[c] + (hi[c] - lo[c]) * u01(rng);
    pts.push_back(x);
  }
  return pts;
}

/// Exact standardised latent variances σ_f² − |L⁻¹k*|² at scaled points zq (one per column of a D×M
/// matrix): k* by the portable row kernel, then one blocked triangular solve for all M right-hand sides
/// (Eigen's TRSM, N²M/2 flops).
/// The raw points as columns of the scaled inputs z (d × points), as exactVariances takes them.
Eigen::MatrixXd scaledColumns(const std::vector<GpVector>& pts, std::size_t d, const GpVector& shift,
                              const GpVector& scale) {
  Eigen::MatrixXd zq(static_cast<Eigen::Index>(d), static_cast<Eigen::Index>(pts.size()));
  for (std::size_t p = 0; p < pts.size(); ++p)
    for (std::size_t c = 0; c < d; ++c)
      zq(static_cast<Eigen::Index>(c), static_cast<Eigen::Index>(p)) =
          scaledInput(pts[p][c], shift[c], scale[c]);
  return zq;
}

Eigen::VectorXd exactVariances(const Eigen::MatrixXd& l, const std::vector<double>& z, std::size_t np,
                               std::size_t d, double sf2, const Eigen::MatrixXd& zq) {
  const Eigen::Index n = l.rows();
  const Eigen::Index cols = zq.cols();
  Eigen::MatrixXd ks(n, cols);
  std::vector<double> zero(np, 0.0), row(np, 0.0);
  for (Eigen::Index c = 0; c < cols; ++c) {
    (void)seKernelRowGeneric(z.data(), np, d, zq.col(c).data(), sf2, zero.data(), row.data());
    std::copy(row.begin(), row.begin() + n, ks.col(c).data());
  }
  l.triangularView<Eigen::Lower>().solveInPlace(ks);
  return (sf2 - ks.colwise().squaredNorm().array()).matrix().transpose();
}

/// Catmull-Rom weights of the four nodes around a point at fraction u ∈ [0, 1] of its cell.
inline void catmullRom(double u, double* w) noexcept {
  w[0] = 0.5 * u * ((2.0 - u) * u - 1.0);
  w[1] = 0.5 * ((3.0 * u - 5.0) * u * u + 2.0);
  w[2] = 0.5 * u * ((4.0 - 3.0 * u) * u + 1.0);
  w[3] = 0.5 * (u - 1.0) * u * u;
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
  if (!positive(m.sigma_scale) || !std::isfinite(m.sensor_noise_sd_n) || m.sensor_noise_sd_n < 0.0)
    return fail(error, "sigma scale not positive and finite, or sensor noise negative or non-finite");
  for (std::size_t k = 0; k < d; ++k) {
    if (!positive(h.length_scale[k]) || !positive(m.norm.input_scale[k]) ||
        !std::isfinite(m.norm.input_mean[k]))
      return fail(error, "length scale or input scale not positive and finite");
    if (!std::isfinite(m.range_min[k]) || !std::isfinite(m.range_max[k]) || m.range_min[k] > m.range_max[k])
      return fail(error, "training range not finite or min > max");
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (!(m.chol[i * (i + 1) / 2 + i] > 0.0))
      return fail(error, "Cholesky factor has a non-positive diagonal");
  }

  d_ = d;
  mode_ = mode;
  shift_.fill(0.0);
  scale_.fill(0.0);
  for (std::size_t k = 0; k < d; ++k) {
    shift_[k] = m.norm.input_mean[k];
    scale_[k] = scaledInputFactor(m.norm, h, k);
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
  true_scale2_ = m.sigma_scale * m.sigma_scale;
  {
    const double s = m.sensor_noise_sd_n / y_scale_n_;
    model_noise2_ = std::max(0.0, sn2_ - s * s);
  }

  const std::size_t np = padded(n);
  np_ = np;
  z_.assign(d * np, 0.0);  // dim-major, so the kernel row runs over 4 points per SIMD step
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t k = 0; k < d; ++k)
      z_[k * np + i] = scaledInput(m.inputs[i * d + k], shift_[k], scale_[k]);
  alpha_.assign(np, 0.0);  // padded points have α = 0: they add nothing to the mean
  std::copy(m.alpha.begin(), m.alpha.end(), alpha_.begin());
  k_.assign(np, 0.0);
  v_.assign(np, 0.0);
  row_.assign(n + 1, 0);
  l_off_.clear();
  l_rdiag_.clear();
  linv_f32_.clear();
  k32_.clear();
  var_bound_n2_ = 0.0;
  auto lAt = [&](std::size_t i, std::size_t j) { return m.chol[i * (i + 1) / 2 + j]; };
  grid_.clear();
  grid_h_ = 0.0;
  grid_err_n_ = 0.0;
  if (mode == GpVarianceMode::kGrid) {
    n_ = n;
    if (!buildGrid(m, error)) {
      n_ = 0;
      return false;
    }
  } else if (mode == GpVarianceMode::kExact) {
    for (std::size_t i = 0; i < n; ++i) row_[i + 1] = row_[i] + padded(i);
    l_off_.assign(row_[n], 0.0);
    l_rdiag_.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      for (std::size_t j = 0; j < i; ++j) l_off_[row_[i] + j] = lAt(i, j);
      l_rdiag_[i] = 1.0 / lAt(i, i);  // a multiply on the row-to-row critical path instead of a divide
    }
  } else {
    // L⁻¹ in float64 by column blocks: block j0 solves L[j0:, j0:]·X = I (rows above j0 of L⁻¹ are zero), a
    // blocked triangular solve (TRSM) of N³/6 flops in all instead of the scalar column-by-column loop.
    const Eigen::MatrixXd lf = denseFactor(m);
    const auto ni = static_cast<Eigen::Index>(n);
    Eigen::MatrixXd inv = Eigen::MatrixXd::Zero(ni, ni);
    constexpr Eigen::Index kBlock = 64;
    for (Eigen::Index j0 = 0; j0 < ni; j0 += kBlock) {
      const Eigen::Index jb = std::min(kBlock, ni - j0);
      auto blk = inv.block(j0, j0, ni - j0, jb);
      blk.topRows(jb).setIdentity();
      lf.bottomRightCorner(ni - j0, ni - j0).triangularView<Eigen::Lower>().solveInPlace(blk);
    }
    auto invAt = [&](std::size_t i, std::size_t j) {
      return inv(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j));
    };
    for (std::size_t i = 0; i < n; ++i) row_[i + 1] = row_[i] + padded(i + 1);
    linv_f32_.assign(row_[n], 0.0f);
    k32_.assign(np, 0.0f);
    // Row i's dot Σ_j fl(L⁻¹_ij)·fl(k_j) with float32 accumulation over T_i terms per lane errs by at most
    //   ε_i = (2u + γ_{T_i})·Σ_j |L⁻¹_ij| |k_j| ≤ u (T_i + 4) · 1.01 · σ_f² Σ_j |L⁻¹_ij|,   u = 2⁻²⁴
    // (Higham, "Accuracy and Stability of Numerical Algorithms", §3.1; |k_j| ≤ σ_f²; the extra 2u covers the
    // float64 error of L⁻¹ itself). Then |δ(vᵀv)| ≤ 2‖v‖‖ε‖ + ‖ε‖² with ‖v‖ ≤ σ_f, and load() below checks
    // the bound empirically at a sample of training inputs and box points.
    const double u = std::ldexp(1.0, -24);
    double eps2 = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      double abs_row = 0.0;
      for (std::size_t j = 0; j <= i; ++j) {
        linv_f32_[row_[i] + j] = static_cast<float>(invAt(i, j));
        abs_row += std::fabs(invAt(i, j));
      }
      const double terms = static_cast<double>(kF32SumTerms(padded(i + 1)));
      const double eps_i = u * (terms + 4.0) * 1.01 * sf2_ * abs_row;
      eps2 += eps_i * eps_i;
    }
    if (!std::isfinite(eps2)) return fail(error, "float32 inverse factor overflows");
    const double eps = std::sqrt(eps2);
    // + n·2⁻⁵² σ_f² for the float64 accumulation of vᵀv itself.
    var_bound_n2_ = (2.0 * std::sqrt(sf2_) * eps + eps2 + static_cast<double>(n) * std::ldexp(sf2_, -52)) *
                    y_scale_n_ * y_scale_n_;
    // Empirical check of the bound at 32 training inputs and 32 random box points (seeded by the model)
    // against the exact variance of one blocked triangular solve: 64·N²/2 flops, O(N²), load only.
    const std::vector<GpVector> pts = checkPoints(m, lo_, hi_, 32, 32);
    const Eigen::MatrixXd zq = scaledColumns(pts, d, shift_, scale_);
    const Eigen::VectorXd var_exact = exactVariances(lf, z_, np, d, sf2_, zq);
    n_ = n;
    for (std::size_t p = 0; p < pts.size(); ++p) {
      const double var_exact_n2 =
          std::max(0.0, var_exact(static_cast<Eigen::Index>(p))) * y_scale_n_ * y_scale_n_;
      GpPrediction pr;
      predict(pts[p], pr);
      if (!(std::fabs(pr.latent_sd_n * pr.latent_sd_n - var_exact_n2) <= var_bound_n2_)) {
        n_ = 0;
        return fail(error,
                    "float32 variance exceeds its error bound at a check point (ill-conditioned model)");
      }
    }
  }
  n_ = n;
  return true;
}

const char* toString(GpVarianceMode mode) noexcept {
  switch (mode) {
    case GpVarianceMode::kExact:
      return "exact";
    case GpVarianceMode::kFloat32:
      return "float32";
    case GpVarianceMode::kGrid:
      return "grid";
  }
  return "?";
}

bool parseVarianceMode(const std::string& name, GpVarianceMode& mode) noexcept {
  for (GpVarianceMode m : {GpVarianceMode::kExact, GpVarianceMode::kFloat32, GpVarianceMode::kGrid}) {
    if (name == toString(m)) {
      mode = m;
      return true;
    }
  }
  return false;
}

bool GpJawPredictor::buildGrid(const GpJawModel& m, std::string& error) {
  const std::size_t n = n_;
  const std::size_t d = d_;
  if (d > 3)
    return fail(error,
                "grid variance supports 2 or 3 inputs; this model has 4 (wrist input): use exact or float32");
  const Eigen::MatrixXd lf = denseFactor(m);
  GpVector zhi{};
  for (std::size_t k = 0; k < d; ++k) {
    zlo_[k] = scaledInput(lo_[k], shift_[k], scale_[k]);
    zhi[k] = scaledInput(hi_[k], shift_[k], scale_[k]);
  }
  // The check set: 32 training inputs and 512 random box points, exact by one blocked triangular solve.
  const std::vector<GpVector> pts = checkPoints(m, lo_, hi_, 32, 512);
  const Eigen::MatrixXd zq = scaledColumns(pts, d, shift_, scale_);
  const Eigen::VectorXd var_check = exactVariances(lf, z_, np_, d, sf2_, zq);
  const double tol_n = kGridSigmaTolerance * std::sqrt(sn2_) * y_scale_n_;
  auto sigmaN = [&](double var) { return y_scale_n_ * std::sqrt(std::clamp(var, 0.0, sf2_) + sn2_); };
  // Spacing 0.5 in z first (the SE kernel's scale is 1), halved until the check set's worst error is within
  // half the stated bound (a margin for points the sample missed).
  for (double h = 0.5;; h *= 0.5) {
    std::size_t nodes = 1;
    for (std::size_t k = 0; k < d; ++k) {
      const double cells = std::max(1.0, std::ceil((zhi[k] - zlo_[k]) / h));
      if (cells > static_cast<double>(kGridMaxNodes))
        return fail(error, "grid variance: box too wide for the table");
      grid_cells_[k] = static_cast<std::size_t>(cells);
      grid_inv_h_[k] = cells / std::max(zhi[k] - zlo_[k], 1e-300);
      nodes *= grid_cells_[k] + 3;
    }
    if (nodes > kGridMaxNodes)
      return fail(error, "grid variance needs more than " + std::to_string(kGridMaxNodes) +
                             " nodes per jaw to meet its bound (length scales short against the range): "
                             "use exact or float32");
    std::size_t stride = 1;
    for (std::size_t k = d; k-- > 0;) {
      grid_stride_[k] = stride;
      stride *= grid_cells_[k] + 3;
    }
    grid_.assign(nodes, 0.0);
    // Node coordinates in chunks, each chunk one TRSM.
    constexpr std::size_t kChunk = 1024;
    for (std::size_t g0 = 0; g0 < nodes; g0 += kChunk) {
      const std::size_t gc = std::min(kChunk, nodes - g0);
      Eigen::MatrixXd zn(static_cast<Eigen::Index>(d), static_cast<Eigen::Index>(gc));
      for (std::size_t g = 0; g < gc; ++g) {
        std::size_t rest = g0 + g;
        for (std::size_t k = 0; k < d; ++k) {
          const std::size_t idx = rest / grid_stride_[k];
          rest %= grid_stride_[k];
          zn(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(g)) =
              zlo_[k] + (static_cast<double>(idx) - 1.0) / grid_inv_h_[k];
        }
      }
      const Eigen::VectorXd v = exactVariances(lf, z_, np_, d, sf2_, zn);
      std::copy(v.data(), v.data() + gc, grid_.begin() + static_cast<std::ptrdiff_t>(g0));
    }
    double worst = 0.0;
    for (std::size_t p = 0; p < pts.size(); ++p) {
      GpVector z{};
      for (std::size_t c = 0; c < d; ++c)
        z[c] = zq(static_cast<Eigen::Index>(c), static_cast<Eigen::Index>(p));
      worst = std::max(worst,
                       std::fabs(sigmaN(gridVariance(z)) - sigmaN(var_check(static_cast<Eigen::Index>(p)))));
    }
    if (!std::isfinite(worst)) return fail(error, "grid variance not finite");
    if (worst <= 0.5 * tol_n) {
      grid_h_ = h;
      grid_err_n_ = worst;
      (void)n;
      return true;
    }
  }
}

double GpJawPredictor::gridVariance(const GpVector& z) const noexcept {
  double w[kGpMaxDims][4];
  std::size_t base = 0;
  for (std::size_t k = 0; k < d_; ++k) {
    const double cells = static_cast<double>(grid_cells_[k]);
    const double t = std::clamp((z[k] - zlo_[k]) * grid_inv_h_[k], 0.0, cells);
    const double cell = std::min(std::floor(t), cells - 1.0);
    catmullRom(t - cell, w[k]);
    base += static_cast<std::size_t>(cell) * grid_stride_[k];  // node index cell is position cell − 1
  }
  const double* g = grid_.data() + base;
  double var = 0.0;
  if (d_ == 2) {
    const std::size_t s0 = grid_stride_[0];
    for (int a = 0; a < 4; ++a) {
      const double* r = g + static_cast<std::size_t>(a) * s0;
      var += w[0][a] * (w[1][0] * r[0] + w[1][1] * r[1] + w[1][2] * r[2] + w[1][3] * r[3]);
    }
  } else if (d_ == 3) {
    const std::size_t s0 = grid_stride_[0], s1 = grid_stride_[1];
    for (int a = 0; a < 4; ++a) {
      double pa = 0.0;
      for (int b = 0; b < 4; ++b) {
        const double* r = g + static_cast<std::size_t>(a) * s0 + static_cast<std::size_t>(b) * s1;
        pa += w[1][b] * (w[2][0] * r[0] + w[2][1] * r[1] + w[2][2] * r[2] + w[2][3] * r[3]);
      }
      var += w[0][a] * pa;
    }
  } else {
    for (int a = 0; a < 4; ++a) var += w[0][a] * g[a];
  }
  return var;
}

std::size_t GpJawPredictor::factorBytes() const {
  switch (mode_) {
    case GpVarianceMode::kExact:
      return l_off_.size() * sizeof(double) + l_rdiag_.size() * sizeof(double);
    case GpVarianceMode::kFloat32:
      return linv_f32_.size() * sizeof(float);
    case GpVarianceMode::kGrid:
      return grid_.size() * sizeof(double);
  }
  return 0;
}

double GpJawPredictor::predictMean(const GpVector& x_raw) noexcept {
  GpVector z{};
  for (std::size_t k = 0; k < d_; ++k) z[k] = scaledInput(x_raw[k], shift_[k], scale_[k]);
  // The same row kernel and de-standardisation as predict(), so the two means are equal bit for bit.
  return y_mean_n_ + y_scale_n_ * kKernelRow(z_.data(), np_, d_, z.data(), sf2_, alpha_.data(), k_.data());
}

void GpJawPredictor::predict(const GpVector& x_raw, GpPrediction& out) noexcept {
  const std::size_t n = n_;
  const std::size_t d = d_;
  GpVector z{};
  bool out_of_range = false;
  for (std::size_t k = 0; k < d; ++k) {
    // A NaN input fails both comparisons' negation below and is reported out of range.
    if (!(x_raw[k] >= lo_[k] && x_raw[k] <= hi_[k])) out_of_range = true;
    z[k] = scaledInput(x_raw[k], shift_[k], scale_[k]);
  }
  // k*_i and the mean k*ᵀα (Alg. 2.1 line 4). Padded points get k = 0 so they add nothing below.
  const double mean_s = kKernelRow(z_.data(), np_, d, z.data(), sf2_, alpha_.data(), k_.data());
  if (mode_ == GpVarianceMode::kGrid) {
    // Inside the box the table; outside it (OOD already) the prior σ_f², the honest maximum.
    const double var_s = out_of_range ? sf2_ : std::clamp(gridVariance(z), 0.0, sf2_);
    out.mean_n = y_mean_n_ + y_scale_n_ * mean_s;
    out.latent_sd_n = y_scale_n_ * std::sqrt(var_s);
    out.sigma_n = trueForceSdN(var_s);
    out.out_of_range = out_of_range;
    out.out_of_distribution = out_of_range || out.latent_sd_n > ood_sd_n_;
    return;
  }
  for (std::size_t i = n; i < np_; ++i) k_[i] = 0.0;
  // vᵀv with v = L⁻¹k* (line 5).
  double vtv = 0.0;
  if (mode_ == GpVarianceMode::kExact) {
    // Blocked forward substitution: for rows i0..i0+7 the dots with the already solved v[0..i0) are
    // independent (one pass over v for eight rows), then the 8×8 triangle is solved in order.
    const double* l = l_off_.data();
    double* v = v_.data();
    for (std::size_t i0 = 0; i0 < n; i0 += kPad) {
      const std::size_t rows = std::min(kPad, n - i0);
      const double* r[kPad];
      for (std::size_t t = 0; t < kPad; ++t) r[t] = l + row_[std::min(i0 + t, n - 1)];
      double prefix[kPad];
      kDot8F64(r, v, i0, prefix);
      for (std::size_t t = 0; t < rows; ++t) {
        double s = k_[i0 + t] - prefix[t];
        for (std::size_t c = 0; c < t; ++c) s -= r[t][i0 + c] * v[i0 + c];
        const double vi = s * l_rdiag_[i0 + t];
        v[i0 + t] = vi;
        vtv += vi * vi;
      }
    }
  } else {
    for (std::size_t i = 0; i < np_; ++i) k32_[i] = static_cast<float>(k_[i]);
    const float* l = linv_f32_.data();
    const float* k = k32_.data();
    // Rows i0..i0+7 all have the padded length i0 + 8; two groups of four share each load of k.
    for (std::size_t i0 = 0; i0 < n; i0 += kPad) {
      const std::size_t rows = std::min(kPad, n - i0);
      for (std::size_t g = 0; g < kPad; g += 4) {
        if (g >= rows) break;
        const float* r[4];
        for (std::size_t t = 0; t < 4; ++t) r[t] = l + row_[std::min(i0 + g + t, n - 1)];
        double vi[4];
        kDot4F32(r, k, i0 + kPad, vi);
        for (std::size_t t = 0; t < 4 && g + t < rows; ++t) vtv += vi[t] * vi[t];
      }
    }
  }
  const double var_s = std::max(0.0, sf2_ - vtv);  // line 6, clamped: rounding can make it negative
  out.mean_n = y_mean_n_ + y_scale_n_ * mean_s;
  out.latent_sd_n = y_scale_n_ * std::sqrt(var_s);
  out.sigma_n = trueForceSdN(var_s);
  out.out_of_range = out_of_range;
  out.out_of_distribution = out_of_range || out.latent_sd_n > ood_sd_n_;
}

double GpJawPredictor::trueForceSdN(double var_s) const noexcept {
  return y_scale_n_ * std::sqrt(true_scale2_ * (var_s + model_noise2_));
}

}  // namespace gripforce::est
