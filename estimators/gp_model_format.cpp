// SPDX-License-Identifier: MIT
#include "estimators/gp_model_format.hpp"

#include <immintrin.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <random>
#include <stdexcept>

#include "estimators/gp_kernel.hpp"
#include "estimators/gp_predictor.hpp"

namespace gripforce::est {
namespace {

static_assert(std::endian::native == std::endian::little || std::endian::native == std::endian::big);

constexpr std::array<std::uint32_t, 256> makeCrcTable() {
  std::array<std::uint32_t, 256> t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? (c >> 1) ^ 0x82F63B78u : c >> 1;
    t[i] = c;
  }
  return t;
}
constexpr auto kCrcTable = makeCrcTable();

constexpr std::size_t kHeaderBytes = 16;
constexpr std::uint8_t kFlagCoupling = 1u << 0;
constexpr std::uint8_t kFlagWristInput = 1u << 1;
constexpr std::uint8_t kFlagRestInput = 1u << 2;

class Writer {
 public:
  void u8(std::uint8_t v) { buf_.push_back(v); }
  void u16(std::uint16_t v) { le(v, 2); }
  void u32(std::uint32_t v) { le(v, 4); }
  void i64(std::int64_t v) { le(static_cast<std::uint64_t>(v), 8); }
  void f64(double v) { le(std::bit_cast<std::uint64_t>(v), 8); }
  void bytes(const std::uint8_t* p, std::size_t n) { buf_.insert(buf_.end(), p, p + n); }
  void str(const std::string& s, std::size_t max, const char* what) {
    if (s.size() > max)
      throw std::invalid_argument(std::string(what) + " longer than " + std::to_string(max));
    u16(static_cast<std::uint16_t>(s.size()));
    bytes(reinterpret_cast<const std::uint8_t*>(s.data()), s.size());
  }
  std::vector<std::uint8_t>& buffer() { return buf_; }

 private:
  void le(std::uint64_t v, int n) {
    for (int i = 0; i < n; ++i) buf_.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
  }
  std::vector<std::uint8_t> buf_;
};

/// Bounds-checked little-endian reader: after the first short read every read fails and returns 0.
class Reader {
 public:
  Reader(const std::uint8_t* p, std::size_t n) : p_(p), n_(n) {}
  [[nodiscard]] bool ok() const { return ok_; }
  [[nodiscard]] std::size_t offset() const { return off_; }
  [[nodiscard]] std::size_t remaining() const { return n_ - off_; }
  std::uint8_t u8() { return static_cast<std::uint8_t>(le(1)); }
  std::uint16_t u16() { return static_cast<std::uint16_t>(le(2)); }
  std::uint32_t u32() { return static_cast<std::uint32_t>(le(4)); }
  std::int64_t i64() { return static_cast<std::int64_t>(le(8)); }
  double f64() { return std::bit_cast<double>(le(8)); }
  bool bytes(std::uint8_t* out, std::size_t n) {
    if (!take(n)) return false;
    std::memcpy(out, p_ + off_ - n, n);
    return true;
  }
  bool str(std::string& s, std::size_t max) {
    const std::size_t len = u16();
    if (!ok_ || len > max || !take(len)) return ok_ = false;
    s.assign(reinterpret_cast<const char*>(p_ + off_ - len), len);
    return true;
  }
  /// Reads count doubles after checking that many bytes are there (so a hostile count never allocates).
  bool f64s(std::vector<double>& v, std::size_t count) {
    if (!ok_ || count > remaining() / 8) return ok_ = false;
    v.resize(count);
    if constexpr (std::endian::native == std::endian::little) {
      // The file is little-endian IEEE 754 as this host: one copy (an N = 1000 factor is 4 MB).
      std::memcpy(v.data(), p_ + off_, count * 8);
      off_ += count * 8;
    } else {
      for (auto& x : v) x = f64();
    }
    return ok_;
  }

 private:
  bool take(std::size_t n) {
    if (!ok_ || n > n_ - off_) return ok_ = false;
    off_ += n;
    return true;
  }
  std::uint64_t le(int n) {
    if (!take(static_cast<std::size_t>(n))) return 0;
    std::uint64_t v = 0;
    for (int i = 0; i < n; ++i)
      v |= static_cast<std::uint64_t>(p_[off_ - static_cast<std::size_t>(n) + i]) << (8 * i);
    return v;
  }
  const std::uint8_t* p_;
  std::size_t n_;
  std::size_t off_ = 0;
  bool ok_ = true;
};

bool fail(std::string& error, const std::string& what) {
  error = what;
  return false;
}

bool finite(double v) { return std::isfinite(v); }

/// Vectors the symmetric kernel products run over at once: α, the three probes and a vector of ones (|K|·1;
/// k ≥ 0, so |K| = K).
constexpr std::size_t kFactorProbes = 3;
constexpr std::size_t kSymVectors = kFactorProbes + 2;

/// The lower part (j < i) of row i of K, k[0..i), against kSymVectors vectors w[c]: dots[c] = Σ_j k_j w_c[j]
/// (row i's own sums) and acc_c[j] += k_j w_c[i] (the mirrored upper part, columns' sums): half the
/// multiply-adds of full rows.
void symRowGeneric(const double* k, std::size_t i, const double* const* w, double* const* acc,
                   double* dots) noexcept {
  for (std::size_t c = 0; c < kSymVectors; ++c) {
    double s = 0.0;
    const double wi = w[c][i];
    for (std::size_t j = 0; j < i; ++j) {
      s += k[j] * w[c][j];
      acc[c][j] += k[j] * wi;
    }
    dots[c] = s;
  }
}

__attribute__((target("avx2,fma"))) void symRowAvx2(const double* k, std::size_t i, const double* const* w,
                                                    double* const* acc, double* dots) noexcept {
  __m256d s[kSymVectors];
  __m256d wi[kSymVectors];
  for (std::size_t c = 0; c < kSymVectors; ++c) {
    s[c] = _mm256_setzero_pd();
    wi[c] = _mm256_set1_pd(w[c][i]);
  }
  std::size_t j = 0;
  for (; j + 4 <= i; j += 4) {
    const __m256d kj = _mm256_loadu_pd(k + j);
#pragma GCC unroll 5
    for (std::size_t c = 0; c < kSymVectors; ++c) {
      s[c] = _mm256_fmadd_pd(kj, _mm256_loadu_pd(w[c] + j), s[c]);
      _mm256_storeu_pd(acc[c] + j, _mm256_fmadd_pd(kj, wi[c], _mm256_loadu_pd(acc[c] + j)));
    }
  }
  for (std::size_t c = 0; c < kSymVectors; ++c) {
    alignas(32) double lane[4];
    _mm256_store_pd(lane, s[c]);
    double t = (lane[0] + lane[1]) + (lane[2] + lane[3]);
    for (std::size_t q = j; q < i; ++q) {
      t += k[q] * w[c][q];
      acc[c][q] += k[q] * w[c][i];
    }
    dots[c] = t;
  }
}

/// Row i of the packed factor, l[0..len), into t = Lᵀw: t_p[j] += l_j·w_p[i] for the probes p = 1..3, and
/// t_ones[j] += |l_j| (so that L·t_ones = |L||Lᵀ|·1).
void ltRowGeneric(const double* l, std::size_t len, const double* const* w, std::size_t i,
                  double* const* t) noexcept {
  for (std::size_t p = 1; p <= kFactorProbes; ++p)
    for (std::size_t j = 0; j < len; ++j) t[p][j] += l[j] * w[p][i];
  for (std::size_t j = 0; j < len; ++j) t[kSymVectors - 1][j] += std::fabs(l[j]);
}

__attribute__((target("avx2,fma"))) void ltRowAvx2(const double* l, std::size_t len, const double* const* w,
                                                   std::size_t i, double* const* t) noexcept {
  const __m256d sign = _mm256_set1_pd(-0.0);
  const __m256d w1 = _mm256_set1_pd(w[1][i]), w2 = _mm256_set1_pd(w[2][i]), w3 = _mm256_set1_pd(w[3][i]);
  std::size_t j = 0;
  for (; j + 4 <= len; j += 4) {
    const __m256d lj = _mm256_loadu_pd(l + j);
    _mm256_storeu_pd(t[1] + j, _mm256_fmadd_pd(lj, w1, _mm256_loadu_pd(t[1] + j)));
    _mm256_storeu_pd(t[2] + j, _mm256_fmadd_pd(lj, w2, _mm256_loadu_pd(t[2] + j)));
    _mm256_storeu_pd(t[3] + j, _mm256_fmadd_pd(lj, w3, _mm256_loadu_pd(t[3] + j)));
    _mm256_storeu_pd(t[4] + j, _mm256_add_pd(_mm256_andnot_pd(sign, lj), _mm256_loadu_pd(t[4] + j)));
  }
  for (; j < len; ++j) {
    for (std::size_t p = 1; p <= kFactorProbes; ++p) t[p][j] += l[j] * w[p][i];
    t[kSymVectors - 1][j] += std::fabs(l[j]);
  }
}
static_assert(kSymVectors == 5, "ltRowAvx2 and lRowAvx2 are written for three probes");

/// Row i of L·t: dots[p] = l·t_p for the probes and dots[ones] = |l|·t_ones.
void lRowGeneric(const double* l, std::size_t len, double* const* t, double* dots) noexcept {
  for (std::size_t p = 1; p < kSymVectors; ++p) {
    double s = 0.0;
    for (std::size_t j = 0; j < len; ++j) s += (p + 1 == kSymVectors ? std::fabs(l[j]) : l[j]) * t[p][j];
    dots[p] = s;
  }
}

__attribute__((target("avx2,fma"))) void lRowAvx2(const double* l, std::size_t len, double* const* t,
                                                  double* dots) noexcept {
  const __m256d sign = _mm256_set1_pd(-0.0);
  __m256d s1 = _mm256_setzero_pd(), s2 = s1, s3 = s1, s4 = s1;
  std::size_t j = 0;
  for (; j + 4 <= len; j += 4) {
    const __m256d lj = _mm256_loadu_pd(l + j);
    s1 = _mm256_fmadd_pd(lj, _mm256_loadu_pd(t[1] + j), s1);
    s2 = _mm256_fmadd_pd(lj, _mm256_loadu_pd(t[2] + j), s2);
    s3 = _mm256_fmadd_pd(lj, _mm256_loadu_pd(t[3] + j), s3);
    s4 = _mm256_fmadd_pd(_mm256_andnot_pd(sign, lj), _mm256_loadu_pd(t[4] + j), s4);
  }
  const __m256d acc[4] = {s1, s2, s3, s4};
  for (std::size_t p = 1; p < kSymVectors; ++p) {
    alignas(32) double lane[4];
    _mm256_store_pd(lane, acc[p - 1]);
    double s = (lane[0] + lane[1]) + (lane[2] + lane[3]);
    for (std::size_t q = j; q < len; ++q) s += (p + 1 == kSymVectors ? std::fabs(l[q]) : l[q]) * t[p][q];
    dots[p] = s;
  }
}

/// Checks L·Lᵀ = K and K·α = y_s in O(N²·D) without forming K or L·Lᵀ (Freivalds' randomised check): for
/// kFactorProbes random ±1 vectors r, K·r against L·(Lᵀr). K is recomputed from the stored inputs and
/// hyperparameters by the run-time row kernel (gp_kernel.hpp; it differs from training's K by rounding only),
/// its lower triangle used one row at a time, mirrored for the upper one. A wrong L passes a probe only if
/// its error E = L·Lᵀ − K has (E·r)_i ≈ 0 in every row; for a row of E with an entry above the tolerance a
/// ±1 vector exposes it with probability ≥ 1/2, so all three miss it with probability ≤ 1/8.
/// Tolerance per row i, from rounding analysis (Higham Thm 10.3 and §3.1, u = 2⁻⁵³): the stored factor
/// satisfies L·Lᵀ = K + ΔK with |ΔK| ≤ γ_{N+1}|L||Lᵀ|, and the two products err by γ_N|K||r| and
/// 2γ_N|L||Lᵀ||r|, so |K·r − L(Lᵀr)|_i ≤ 4(N+2)u·((|K||r|)_i + (|L||Lᵀ||r|)_i), with room to spare for
/// the kernel's own rounding (≤ 4u·σ_f² per entry).
bool checkFactor(const GpJawModel& m, std::string& error) {
  const std::size_t n = m.size();
  const std::size_t d = m.dims;
  const std::size_t np = (n + 7) / 8 * 8;
  const double sf2 = m.hyper.signal_sd * m.hyper.signal_sd;
  const double sn2 = m.hyper.noise_sd * m.hyper.noise_sd;
  std::vector<double> z(d * np, 0.0);  // scaled inputs, dim-major (the predictor's layout)
  for (std::size_t k = 0; k < d; ++k) {
    const double f = scaledInputFactor(m.norm, m.hyper, k);
    for (std::size_t i = 0; i < n; ++i)
      z[k * np + i] = scaledInput(m.inputs[i * d + k], m.norm.input_mean[k], f);
  }
  double y_max = 0.0;
  for (std::size_t i = 0; i < n; ++i)
    y_max = std::max(y_max, std::fabs(standardisedTarget(m.targets[i], m.norm)));
  // w: α, the probes (seeded by the factor's bits, so a given file is always checked the same way), ones.
  std::uint64_t seed = 0x243F6A8885A308D3ull ^ n;
  for (std::size_t i = 0; i < n; ++i)
    seed = (seed ^ std::bit_cast<std::uint64_t>(m.chol[i * (i + 1) / 2])) * 0x100000001B3ull;
  std::mt19937_64 rng(seed);
  std::vector<double> w(kSymVectors * np, 0.0), kw(kSymVectors * np, 0.0);
  std::copy(m.alpha.begin(), m.alpha.end(), w.begin());
  for (std::size_t p = 1; p <= kFactorProbes; ++p)
    for (std::size_t i = 0; i < n; ++i) w[p * np + i] = (rng() >> 63) != 0 ? 1.0 : -1.0;
  std::fill(w.begin() + static_cast<std::ptrdiff_t>((kSymVectors - 1) * np), w.end(), 1.0);
  const double* wv[kSymVectors];
  double* kwv[kSymVectors];
  for (std::size_t c = 0; c < kSymVectors; ++c) {
    wv[c] = &w[c * np];
    kwv[c] = &kw[c * np];
  }
  // K·w: the lower triangle row by row (row i's dots) plus the mirrored columns (kw accumulators).
  const SeKernelRowPrefixFn row_kernel = seKernelRowPrefix();
  const auto sym_row = cpuHasAvx2Fma() ? symRowAvx2 : symRowGeneric;
  std::vector<double> zero(np, 0.0), krow(np, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    GpVector zi{};
    for (std::size_t k = 0; k < d; ++k) zi[k] = z[k * np + i];
    (void)row_kernel(z.data(), np, (i + 4) / 4 * 4, d, zi.data(), sf2, zero.data(), krow.data());
    double dots[kSymVectors];
    sym_row(krow.data(), i, wv, kwv, dots);
    for (std::size_t c = 0; c < kSymVectors; ++c) kwv[c][i] += dots[c] + (sf2 + sn2) * wv[c][i];
  }
  const double tol_k_alpha = 1e-7 * std::max(1.0, y_max);
  for (std::size_t i = 0; i < n; ++i)
    if (!(std::fabs(kwv[0][i] - standardisedTarget(m.targets[i], m.norm)) <= tol_k_alpha))
      return fail(error, "α does not solve K·α = y");
  // t = Lᵀw (probes and ones) by rows of the packed factor, with |L| for the ones; then L·t row by row.
  std::vector<double> t(kSymVectors * n, 0.0);
  double* tv[kSymVectors];
  for (std::size_t c = 0; c < kSymVectors; ++c) tv[c] = &t[c * n];
  const auto lt_row = cpuHasAvx2Fma() ? ltRowAvx2 : ltRowGeneric;
  const auto l_row = cpuHasAvx2Fma() ? lRowAvx2 : lRowGeneric;
  for (std::size_t i = 0; i < n; ++i) lt_row(&m.chol[i * (i + 1) / 2], i + 1, wv, i, tv);
  const double u = std::ldexp(1.0, -53);
  for (std::size_t i = 0; i < n; ++i) {
    double dots[kSymVectors];
    l_row(&m.chol[i * (i + 1) / 2], i + 1, tv, dots);
    const double abs_llt = dots[kSymVectors - 1];
    const double tol = 4.0 * static_cast<double>(n + 2) * u * (kwv[kSymVectors - 1][i] + abs_llt);
    for (std::size_t p = 1; p <= kFactorProbes; ++p) {
      const double llr = dots[p];
      if (!(std::fabs(kwv[p][i] - llr) <= tol))
        return fail(error,
                    "Cholesky factor does not reproduce the kernel matrix (randomised check of L·Lᵀ·r = "
                    "K·r fails in row " +
                        std::to_string(i) + ")");
    }
  }
  return true;
}

}  // namespace

namespace {

std::uint32_t crc32cTable(std::uint32_t c, const std::uint8_t* data, std::size_t size) {
  for (std::size_t i = 0; i < size; ++i) c = kCrcTable[(c ^ data[i]) & 0xFFu] ^ (c >> 8);
  return c;
}

/// The same CRC with SSE4.2's crc32 instruction (it implements CRC-32C, reflected): 8 bytes per step,
/// about 10× the table's speed (an N = 1000 model is 8 MB).
__attribute__((target("sse4.2"))) std::uint32_t crc32cSse42(std::uint32_t c, const std::uint8_t* data,
                                                            std::size_t size) {
  std::uint64_t c64 = c;
  std::size_t i = 0;
  for (; i + 8 <= size; i += 8) {
    std::uint64_t w;
    std::memcpy(&w, data + i, 8);
    c64 = _mm_crc32_u64(c64, w);
  }
  return crc32cTable(static_cast<std::uint32_t>(c64), data + i, size - i);
}

const bool kSse42 = __builtin_cpu_supports("sse4.2");

}  // namespace

std::uint32_t crc32c(const std::uint8_t* data, std::size_t size) {
  const std::uint32_t c = kSse42 && std::endian::native == std::endian::little
                              ? crc32cSse42(0xFFFFFFFFu, data, size)
                              : crc32cTable(0xFFFFFFFFu, data, size);
  return c ^ 0xFFFFFFFFu;
}

std::vector<std::uint8_t> serialiseGpModel(const GpModel& model) {
  const GpFeatureConfig& f = model.features;
  const std::size_t d = f.dims();
  Writer w;
  w.bytes(reinterpret_cast<const std::uint8_t*>(kGpModelMagic), kGpModelMagicSize);
  w.u16(kGpModelFormatVersion);
  w.u8(static_cast<std::uint8_t>(f.kind));
  w.u8(static_cast<std::uint8_t>(kJaws));
  w.u32(0);  // total size, patched below
  w.u8(static_cast<std::uint8_t>(d));
  w.u8(static_cast<std::uint8_t>((f.coupling_compensation ? kFlagCoupling : 0) |
                                 (f.wrist_input ? kFlagWristInput : 0) |
                                 (f.rest_input != RestInput::kNone ? kFlagRestInput : 0)));
  w.u8(f.instrument.jaw_motor[0]);
  w.u8(f.instrument.jaw_motor[1]);
  w.u8(f.instrument.wrist_motor);
  w.u8(static_cast<std::uint8_t>(f.rest_input));
  w.u8(0);
  w.u8(0);
  w.f64(f.coupling_rad_rad[0]);
  w.f64(f.coupling_rad_rad[1]);
  w.f64(f.velocity.sample_period_s);
  w.f64(f.velocity.accel_noise_rad_s2);
  w.f64(f.velocity.position_noise_rad);
  w.f64(f.rest_input != RestInput::kNone ? f.rest_travel_rad : 0.0);
  const GpProvenance& p = model.provenance;
  w.bytes(p.source_sha256.data(), p.source_sha256.size());
  w.i64(p.created_unix_s);
  w.str(p.tool_version, kGpMaxToolVersionChars, "tool version");
  w.str(p.instrument, kGpMaxInstrumentChars, "instrument name");
  w.str(p.source_name, kGpMaxSourceNameChars, "source name");
  for (const GpJawModel& m : model.jaws) {
    const std::size_t n = m.size();
    if (m.dims != d)
      throw std::invalid_argument("jaw model dimension differs from the feature configuration");
    if (n < 1 || n > kGpMaxPoints) throw std::invalid_argument("jaw model N outside 1..kGpMaxPoints");
    if (m.inputs.size() != n * d || m.alpha.size() != n || m.chol.size() != n * (n + 1) / 2)
      throw std::invalid_argument("jaw model array sizes do not match N");
    if (m.probes.size() > kGpMaxProbes) throw std::invalid_argument("too many probes");
    w.u32(static_cast<std::uint32_t>(n));
    w.u32(static_cast<std::uint32_t>(m.probes.size()));
    for (std::size_t k = 0; k < d; ++k) w.f64(m.hyper.length_scale[k]);
    w.f64(m.hyper.signal_sd);
    w.f64(m.hyper.noise_sd);
    for (std::size_t k = 0; k < d; ++k) w.f64(m.norm.input_mean[k]);
    for (std::size_t k = 0; k < d; ++k) w.f64(m.norm.input_scale[k]);
    w.f64(m.norm.output_mean_n);
    w.f64(m.norm.output_scale_n);
    for (std::size_t k = 0; k < d; ++k) w.f64(m.range_min[k]);
    for (std::size_t k = 0; k < d; ++k) w.f64(m.range_max[k]);
    w.f64(m.range_margin);
    w.f64(m.ood_latent_sd_n);
    w.f64(m.sigma_scale);
    w.f64(m.sensor_noise_sd_n);
    w.f64(m.log_marginal_likelihood);
    w.f64(m.train_rmse_n);
    for (double v : m.inputs) w.f64(v);
    for (double v : m.targets) w.f64(v);
    for (double v : m.alpha) w.f64(v);
    for (double v : m.chol) w.f64(v);
    for (const GpProbe& q : m.probes) {
      for (std::size_t k = 0; k < d; ++k) w.f64(q.input[k]);
      w.f64(q.mean_n);
      w.f64(q.sigma_n);
    }
  }
  std::vector<std::uint8_t>& b = w.buffer();
  const auto total = static_cast<std::uint32_t>(b.size() + 4);
  for (int i = 0; i < 4; ++i)
    b[12 + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(total >> (8 * i));
  const std::uint32_t crc = crc32c(b.data(), b.size());
  w.u32(crc);
  return std::move(b);
}

bool parseGpModel(const std::uint8_t* data, std::size_t size, GpModel& out, std::string& error) {
  if (data == nullptr || size < kHeaderBytes + 4) return fail(error, "file too short to be a GP model");
  if (std::memcmp(data, kGpModelMagic, kGpModelMagicSize) != 0)
    return fail(error, "not a gripforce GP model (bad magic)");
  Reader r(data, size);
  std::uint8_t magic[kGpModelMagicSize];
  (void)r.bytes(magic, sizeof magic);
  const std::uint16_t version = r.u16();
  if (version != kGpModelFormatVersion)
    return fail(error, "unsupported model format version " + std::to_string(version) + " (this build reads " +
                           std::to_string(kGpModelFormatVersion) + ")");
  const std::uint8_t kind = r.u8();
  const std::uint8_t jaws = r.u8();
  const std::uint32_t total = r.u32();
  if (total != size)
    return fail(error, "size field says " + std::to_string(total) + " bytes but the file has " +
                           std::to_string(size) + " (truncated or padded)");
  if (size > kGpModelMaxBytes) return fail(error, "file larger than the largest valid model");
  std::uint32_t stored_crc = 0;
  for (int i = 0; i < 4; ++i)
    stored_crc |= static_cast<std::uint32_t>(data[size - 4 + static_cast<std::size_t>(i)]) << (8 * i);
  if (crc32c(data, size - 4) != stored_crc) return fail(error, "checksum mismatch: the file is corrupted");
  if (kind != static_cast<std::uint8_t>(EstimatorKind::kGp2) &&
      kind != static_cast<std::uint8_t>(EstimatorKind::kGp3))
    return fail(error, "estimator kind " + std::to_string(kind) + " is not GP2 (1) or GP3 (2)");
  if (jaws != kJaws) return fail(error, "jaw count must be 2");

  GpModel m;
  GpFeatureConfig& f = m.features;
  f.kind = static_cast<EstimatorKind>(kind);
  const std::size_t d = r.u8();
  const std::uint8_t flags = r.u8();
  if ((flags & ~(kFlagCoupling | kFlagWristInput | kFlagRestInput)) != 0)
    return fail(error, "unknown feature flag bits");
  f.coupling_compensation = (flags & kFlagCoupling) != 0;
  f.wrist_input = (flags & kFlagWristInput) != 0;
  const bool rest = (flags & kFlagRestInput) != 0;
  f.instrument.jaw_motor[0] = r.u8();
  f.instrument.jaw_motor[1] = r.u8();
  f.instrument.wrist_motor = r.u8();
  const std::uint8_t rest_kind = r.u8();
  if (rest ? rest_kind != static_cast<std::uint8_t>(RestInput::kTravelTorque) &&
                 rest_kind != static_cast<std::uint8_t>(RestInput::kPlay)
           : rest_kind != 0)
    return fail(error, "rest input kind " + std::to_string(rest_kind) + " does not match feature flag bit 2" +
                           (rest ? " (1 torque or 2 play)" : " (clear: must be 0)"));
  f.rest_input = static_cast<RestInput>(rest_kind);
  if (!f.fitsMaxDims())
    return fail(error, "GP3 with both the wrist and the rest input needs " + std::to_string(f.dims()) +
                           " inputs, more than " + std::to_string(kGpMaxDims));
  if (r.u8() != 0 || r.u8() != 0) return fail(error, "reserved header bytes are not zero");
  if (d != f.dims())
    return fail(error, "input dimension does not match the estimator kind and feature flags");
  if (f.instrument.jaw_motor[0] >= kMotors || f.instrument.jaw_motor[1] >= kMotors ||
      f.instrument.wrist_motor >= kMotors || f.instrument.jaw_motor[0] == f.instrument.jaw_motor[1])
    return fail(error, "motor indices out of range or both jaws on one motor");
  if (f.instrument.wrist_motor == f.instrument.jaw_motor[0] ||
      f.instrument.wrist_motor == f.instrument.jaw_motor[1])
    return fail(error, "the wrist motor is also a jaw motor");  // as [protocol] refuses it
  f.coupling_rad_rad[0] = r.f64();
  f.coupling_rad_rad[1] = r.f64();
  f.velocity.sample_period_s = r.f64();
  f.velocity.accel_noise_rad_s2 = r.f64();
  f.velocity.position_noise_rad = r.f64();
  for (const double c : f.coupling_rad_rad) {
    if (!(std::fabs(c) <= kGpMaxCouplingRadRad))  // NaN fails too
      return fail(error, "coupling coefficient " + std::to_string(c) + " outside ±" +
                             std::to_string(kGpMaxCouplingRadRad) + " rad/rad (or not finite)");
  }
  if (!(f.velocity.sample_period_s > 0.0 && finite(f.velocity.sample_period_s)) ||
      !(f.velocity.accel_noise_rad_s2 > 0.0 && finite(f.velocity.accel_noise_rad_s2)) ||
      !(f.velocity.position_noise_rad > 0.0 && finite(f.velocity.position_noise_rad)))
    return fail(error, "velocity filter configuration not positive and finite");
  f.rest_travel_rad = r.f64();
  if (rest ? !(f.rest_travel_rad > 0.0 && f.rest_travel_rad <= kGpMaxRestTravelRad)  // NaN fails too
           : std::bit_cast<std::uint64_t>(f.rest_travel_rad) != 0)
    return fail(error, rest ? "rest input travel " + std::to_string(f.rest_travel_rad) + " rad outside (0, " +
                                  std::to_string(kGpMaxRestTravelRad) + "]"
                            : std::string("rest input travel is not +0 without the rest input"));
  GpProvenance& p = m.provenance;
  (void)r.bytes(p.source_sha256.data(), p.source_sha256.size());
  p.created_unix_s = r.i64();
  if (!r.str(p.tool_version, kGpMaxToolVersionChars) || !r.str(p.instrument, kGpMaxInstrumentChars) ||
      !r.str(p.source_name, kGpMaxSourceNameChars))
    return fail(error, "provenance strings truncated or too long");

  for (std::size_t j = 0; j < kJaws; ++j) {
    const std::string jaw = j == 0 ? "left jaw: " : "right jaw: ";
    GpJawModel& jm = m.jaws[j];
    jm.dims = d;
    const std::size_t n = r.u32();
    const std::size_t probes = r.u32();
    if (!r.ok()) return fail(error, jaw + "truncated");
    if (n < 1 || n > kGpMaxPoints)
      return fail(error, jaw + "N = " + std::to_string(n) + " outside 1.." + std::to_string(kGpMaxPoints));
    if (probes > kGpMaxProbes) return fail(error, jaw + "too many probes");
    for (std::size_t k = 0; k < d; ++k) jm.hyper.length_scale[k] = r.f64();
    jm.hyper.signal_sd = r.f64();
    jm.hyper.noise_sd = r.f64();
    for (std::size_t k = 0; k < d; ++k) jm.norm.input_mean[k] = r.f64();
    for (std::size_t k = 0; k < d; ++k) jm.norm.input_scale[k] = r.f64();
    jm.norm.output_mean_n = r.f64();
    jm.norm.output_scale_n = r.f64();
    for (std::size_t k = 0; k < d; ++k) jm.range_min[k] = r.f64();
    for (std::size_t k = 0; k < d; ++k) jm.range_max[k] = r.f64();
    jm.range_margin = r.f64();
    jm.ood_latent_sd_n = r.f64();
    jm.sigma_scale = r.f64();
    jm.sensor_noise_sd_n = r.f64();
    jm.log_marginal_likelihood = r.f64();
    jm.train_rmse_n = r.f64();
    if (!r.f64s(jm.inputs, n * d) || !r.f64s(jm.targets, n) || !r.f64s(jm.alpha, n) ||
        !r.f64s(jm.chol, n * (n + 1) / 2))
      return fail(error, jaw + "truncated training arrays");
    if (!finite(jm.log_marginal_likelihood) || !finite(jm.train_rmse_n))
      return fail(error, jaw + "non-finite likelihood or RMSE");
    if (!(jm.range_margin >= 0.0 && jm.range_margin <= kGpMaxRangeMargin))
      return fail(error, jaw + "range margin " + std::to_string(jm.range_margin) + " outside 0.." +
                             std::to_string(kGpMaxRangeMargin) + " (fraction of the training range)");
    jm.probes.resize(probes);
    for (GpProbe& q : jm.probes) {
      for (std::size_t k = 0; k < d; ++k) q.input[k] = r.f64();
      q.mean_n = r.f64();
      q.sigma_n = r.f64();
    }
    if (!r.ok()) return fail(error, jaw + "truncated probes");
    // Structural checks (sizes, finiteness, positivity) are the predictor's own load checks.
    GpJawPredictor predictor;
    std::string why;
    if (!predictor.load(jm, GpVarianceMode::kExact, why)) return fail(error, jaw + why);
    if (!checkFactor(jm, why)) return fail(error, jaw + why);
    for (std::size_t q = 0; q < jm.probes.size(); ++q) {
      const GpProbe& pr = jm.probes[q];
      for (std::size_t k = 0; k < d; ++k)
        if (!finite(pr.input[k])) return fail(error, jaw + "probe input not finite");
      GpPrediction got;
      predictor.predict(pr.input, got);
      const double tol_mean = 1e-9 * std::max(1.0, std::fabs(pr.mean_n));
      const double tol_sd = 1e-9 * std::max(1.0, std::fabs(pr.sigma_n));
      if (!(std::fabs(got.mean_n - pr.mean_n) <= tol_mean) ||
          !(std::fabs(got.sigma_n - pr.sigma_n) <= tol_sd))
        return fail(error, jaw + "probe " + std::to_string(q) + " gives mean " + std::to_string(got.mean_n) +
                               " σ " + std::to_string(got.sigma_n) + ", the file says " +
                               std::to_string(pr.mean_n) + " σ " + std::to_string(pr.sigma_n));
    }
  }
  if (r.remaining() != 4) return fail(error, "bytes left over before the checksum");
  out = std::move(m);
  return true;
}

}  // namespace gripforce::est
