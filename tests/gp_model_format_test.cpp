// SPDX-License-Identifier: MIT
// The frozen GP model format (docs/model-format.md): round trip, and refusal of truncated, corrupted and
// hostile buffers (with a valid checksum recomputed, so the field checks behind the CRC are exercised).
#include "estimators/gp_model_format.hpp"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>

#include "estimators/gp_train.hpp"

namespace est = gripforce::est;

namespace {

est::GpModel makeModel(est::EstimatorKind kind = est::EstimatorKind::kGp3, std::size_t n = 24,
                       est::RestInput rest = est::RestInput::kNone) {
  est::GpModel m;
  m.features.kind = kind;
  m.features.coupling_compensation = true;
  m.features.coupling_rad_rad = {0.31, -0.12};
  m.features.wrist_input = false;
  m.features.rest_input = rest;
  m.features.rest_travel_rad = rest == est::RestInput::kNone ? 0.0 : 0.0375;
  m.provenance.source_sha256.fill(0xAB);
  m.provenance.created_unix_s = 1765000000;
  m.provenance.tool_version = "0.1.0";
  m.provenance.instrument = "Raven-II 10 mm gripper";
  m.provenance.source_name = "bench.log";
  const std::size_t d = m.features.dims();
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  est::GpTrainConfig c;
  c.optimize = false;
  c.initial = est::paperHyper(d);
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    std::vector<double> x, y;
    for (std::size_t i = 0; i < n; ++i) {
      double s = 0.0;
      for (std::size_t k = 0; k < d; ++k) {
        x.push_back(u(rng) * (k + 1));
        s += x.back();
      }
      y.push_back(3.0 * std::sin(s) + 0.1 * static_cast<double>(j));
    }
    m.jaws[j] = est::trainJaw(x, y, d, c);
  }
  return m;
}

void resealCrc(std::vector<std::uint8_t>& b) {
  const std::uint32_t crc = est::crc32c(b.data(), b.size() - 4);
  for (int i = 0; i < 4; ++i)
    b[b.size() - 4 + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(crc >> (8 * i));
}

void putU32(std::vector<std::uint8_t>& b, std::size_t at, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) b[at + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(v >> (8 * i));
}

void putF64(std::vector<std::uint8_t>& b, std::size_t at, double v) {
  const auto u = std::bit_cast<std::uint64_t>(v);
  for (int i = 0; i < 8; ++i) b[at + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(u >> (8 * i));
}

/// Offset of the left jaw's N field.
std::size_t jawOffset(const est::GpModel& m) {
  const auto& p = m.provenance;
  return 72 + 32 + 8 + 2 + p.tool_version.size() + 2 + p.instrument.size() + 2 + p.source_name.size();
}

bool parses(const std::vector<std::uint8_t>& b, std::string* why = nullptr) {
  est::GpModel out;
  std::string err;
  const bool ok = est::parseGpModel(b.data(), b.size(), out, err);
  if (why) *why = err;
  if (!ok) {
    EXPECT_FALSE(err.empty());
  }
  return ok;
}

}  // namespace

/// f64 fields of a jaw before its arrays besides the 5·D per-input ones: σ_f, σ_n, μ_y, s_y, margin, OOD
/// threshold, κ, sensor noise, LML, training RMSE (docs/model-format.md).
constexpr std::size_t kJawScalars = 10;

TEST(GpModelFormat, crc32cMatchesTheStandardCheckValue) {
  const char* s = "123456789";
  EXPECT_EQ(est::crc32c(reinterpret_cast<const std::uint8_t*>(s), 9), 0xE3069283u);  // RFC 3720 check value
}

TEST(GpModelFormat, roundTripPreservesEveryField) {
  const est::GpModel m = makeModel();
  const auto bytes = est::serialiseGpModel(m);
  est::GpModel r;
  std::string err;
  ASSERT_TRUE(est::parseGpModel(bytes.data(), bytes.size(), r, err)) << err;
  EXPECT_EQ(r.features.kind, m.features.kind);
  EXPECT_EQ(r.features.coupling_compensation, true);
  EXPECT_EQ(r.features.coupling_rad_rad, m.features.coupling_rad_rad);
  EXPECT_EQ(r.features.wrist_input, false);
  EXPECT_EQ(r.features.velocity.accel_noise_rad_s2, m.features.velocity.accel_noise_rad_s2);
  EXPECT_EQ(r.provenance.source_sha256, m.provenance.source_sha256);
  EXPECT_EQ(r.provenance.created_unix_s, m.provenance.created_unix_s);
  EXPECT_EQ(r.provenance.instrument, m.provenance.instrument);
  EXPECT_EQ(r.provenance.tool_version, m.provenance.tool_version);
  EXPECT_EQ(r.provenance.source_name, m.provenance.source_name);
  for (std::size_t j = 0; j < est::kJaws; ++j) {
    const auto &a = m.jaws[j], &b = r.jaws[j];
    EXPECT_EQ(a.hyper.length_scale, b.hyper.length_scale);
    EXPECT_EQ(a.hyper.signal_sd, b.hyper.signal_sd);
    EXPECT_EQ(a.norm.input_mean, b.norm.input_mean);
    EXPECT_EQ(a.norm.input_scale, b.norm.input_scale);
    EXPECT_EQ(a.norm.output_scale_n, b.norm.output_scale_n);
    EXPECT_EQ(a.range_min, b.range_min);
    EXPECT_EQ(a.range_max, b.range_max);
    EXPECT_EQ(a.ood_latent_sd_n, b.ood_latent_sd_n);
    EXPECT_EQ(a.log_marginal_likelihood, b.log_marginal_likelihood);
    EXPECT_EQ(a.inputs, b.inputs);
    EXPECT_EQ(a.targets, b.targets);
    EXPECT_EQ(a.alpha, b.alpha);
    EXPECT_EQ(a.chol, b.chol);
    ASSERT_EQ(a.probes.size(), b.probes.size());
    EXPECT_EQ(a.probes.back().mean_n, b.probes.back().mean_n);
  }
  EXPECT_EQ(est::serialiseGpModel(r), bytes);  // byte-identical re-serialisation
}

TEST(GpModelFormat, roundTripPreservesTheRestInputAndItsTravel) {
  for (const est::RestInput rest : {est::RestInput::kTravelTorque, est::RestInput::kPlay}) {
    const est::GpModel m = makeModel(est::EstimatorKind::kGp3, 12, rest);
    ASSERT_EQ(m.features.dims(), 4u);
    const auto bytes = est::serialiseGpModel(m);
    EXPECT_EQ(bytes[8], 2u);              // format version 2
    EXPECT_EQ(bytes[17], 0x01u | 0x04u);  // coupling, rest input
    EXPECT_EQ(bytes[21], static_cast<std::uint8_t>(rest));
    double travel = 0.0;
    std::memcpy(&travel, bytes.data() + 64, 8);  // little-endian host (the CRC code assumes none)
    EXPECT_EQ(travel, 0.0375);
    est::GpModel r;
    std::string err;
    ASSERT_TRUE(est::parseGpModel(bytes.data(), bytes.size(), r, err)) << err;
    EXPECT_EQ(r.features.rest_input, rest);
    EXPECT_EQ(r.features.rest_travel_rad, 0.0375);
    EXPECT_EQ(r.jaws[0].dims, 4u);
    EXPECT_EQ(est::serialiseGpModel(r), bytes);
  }
  const auto none = est::serialiseGpModel(makeModel());
  EXPECT_EQ(none[17], 0x01u);
  EXPECT_EQ(none[21], 0u);
  for (std::size_t i = 64; i < 72; ++i) EXPECT_EQ(none[i], 0u) << i;  // travel +0 without a rest input
}

TEST(GpModelFormat, restInputFieldsAndOtherVersionsAreRejectedEvenWithAValidChecksum) {
  const est::GpModel m = makeModel(est::EstimatorKind::kGp2, 10, est::RestInput::kPlay);
  const auto b = est::serialiseGpModel(m);
  ASSERT_TRUE(parses(b));
  struct Case {
    std::size_t at;      ///< byte offset
    std::uint8_t value;  ///< written there
    const char* why;
  };
  for (const Case& k :
       {Case{17, 0x01, "rest input kind"},            // kind 2 without flag bit 2
        Case{17, 0x0D, "unknown feature flag bits"},  // bit 3
        Case{17, 0x85, "unknown feature flag bits"},  // bit 7
        Case{21, 0, "rest input kind 0"},             // flag bit 2 without a kind
        Case{21, 3, "rest input kind 3"}, Case{8, 1, "unsupported model format version 1"},
        Case{8, 3, "unsupported model format version 3"}, Case{22, 1, "reserved"}, Case{23, 1, "reserved"}}) {
    auto c = b;
    c[k.at] = k.value;
    resealCrc(c);
    std::string why;
    EXPECT_FALSE(parses(c, &why)) << k.why;
    EXPECT_NE(why.find(k.why), std::string::npos) << why;
  }
  for (const double travel : {0.0, -0.01, 100.5, std::nan(""), std::numeric_limits<double>::infinity()}) {
    auto c = b;
    putF64(c, 64, travel);
    resealCrc(c);
    std::string why;
    EXPECT_FALSE(parses(c, &why)) << travel;
    EXPECT_NE(why.find("rest input travel"), std::string::npos) << why;
  }
  auto c = b;
  putF64(c, 64, 100.0);  // the limit itself is allowed
  resealCrc(c);
  EXPECT_TRUE(parses(c));
  // Without the rest input the travel must be +0 (not −0, not a stray value).
  const auto plain = est::serialiseGpModel(makeModel(est::EstimatorKind::kGp2, 10));
  for (const double travel : {-0.0, 0.05}) {
    auto p = plain;
    putF64(p, 64, travel);
    resealCrc(p);
    std::string why;
    EXPECT_FALSE(parses(p, &why)) << travel;
    EXPECT_NE(why.find("rest input travel is not +0"), std::string::npos) << why;
  }
  // GP3 with the wrist and the rest input would need 5 inputs: refused, whatever D says.
  const est::GpModel g3 = makeModel(est::EstimatorKind::kGp3, 10, est::RestInput::kTravelTorque);
  auto w = est::serialiseGpModel(g3);
  w[17] |= 0x02;  // add the wrist input
  resealCrc(w);
  std::string why;
  EXPECT_FALSE(parses(w, &why));
  EXPECT_NE(why.find("needs 5 inputs"), std::string::npos) << why;
}

TEST(GpModelFormat, truncationAtEveryLengthIsRejected) {
  const auto bytes = est::serialiseGpModel(makeModel());
  for (std::size_t len = 0; len < bytes.size(); ++len) {
    std::vector<std::uint8_t> t(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(len));
    ASSERT_FALSE(parses(t)) << len;
  }
  auto padded = bytes;
  padded.push_back(0);
  EXPECT_FALSE(parses(padded));
}

TEST(GpModelFormat, everySingleBitFlipIsRejected) {
  const auto bytes = est::serialiseGpModel(makeModel(est::EstimatorKind::kGp2, 8));
  for (std::size_t i = 0; i < bytes.size(); ++i) {
    for (int bit = 0; bit < 8; ++bit) {
      auto c = bytes;
      c[i] ^= static_cast<std::uint8_t>(1u << bit);
      ASSERT_FALSE(parses(c)) << "byte " << i << " bit " << bit;
    }
  }
}

TEST(GpModelFormat, hugeNWithValidChecksumIsRejectedWithoutAllocating) {
  const est::GpModel m = makeModel();
  auto b = est::serialiseGpModel(m);
  for (std::uint32_t n : {0u, 1025u, 0x7FFFFFFFu, 0xFFFFFFFFu, 23u, 25u}) {
    auto c = b;
    putU32(c, jawOffset(m), n);
    resealCrc(c);
    std::string why;
    EXPECT_FALSE(parses(c, &why)) << n;
  }
  auto c = b;
  putU32(c, jawOffset(m) + 4, 1000);  // probe count
  resealCrc(c);
  EXPECT_FALSE(parses(c));
}

TEST(GpModelFormat, nonFiniteOrInconsistentNumbersAreRejected) {
  const est::GpModel m = makeModel();
  const auto b = est::serialiseGpModel(m);
  const std::size_t d = m.features.dims();
  const std::size_t jaw = jawOffset(m) + 8;  // first hyperparameter ℓ_1
  const std::size_t n = m.jaws[0].size();
  const std::size_t arrays = jaw + 8 * (5 * d + kJawScalars);
  const std::size_t alpha0 = arrays + 8 * (n * d + n);
  const std::size_t chol0 = alpha0 + 8 * n;
  const std::size_t probes0 = chol0 + 8 * (n * (n + 1) / 2);
  struct Case {
    std::size_t at;
    double value;
    const char* what;
  };
  const double nan = std::nan("");
  for (const Case& k :
       {Case{jaw, nan, "ℓ NaN"}, Case{jaw, -1.0, "ℓ negative"}, Case{jaw, 1.3, "ℓ changed"},
        Case{jaw + 8 * d, 0.0, "σ_f zero"}, Case{jaw + 8 * (d + 1), INFINITY, "σ_n ∞"},
        Case{arrays, nan, "input NaN"}, Case{arrays, 0.123, "input changed"}, Case{alpha0, nan, "α NaN"},
        Case{alpha0 + 8, 0.5, "α changed"}, Case{chol0, -1.0, "L negative diagonal"},
        Case{chol0 + 8, 0.77, "L changed"}, Case{probes0 + 8 * d, 99.0, "probe mean changed"},
        Case{24, nan, "coupling NaN"}, Case{40, 0.0, "velocity dt zero"},
        Case{jaw + 8 * (5 * d + 6), 0.0, "κ zero"}, Case{jaw + 8 * (5 * d + 6), nan, "κ NaN"},
        Case{jaw + 8 * (5 * d + 6), 2.0, "κ changed (probe σ)"},
        Case{jaw + 8 * (5 * d + 7), -0.1, "sensor noise negative"}}) {
    auto c = b;
    putF64(c, k.at, k.value);
    resealCrc(c);
    std::string why;
    EXPECT_FALSE(parses(c, &why)) << k.what;
  }
  // Header fields.
  auto c = b;
  c[8] = 1;  // version 1: its σ was that of a measured force, no κ, no rest input
  resealCrc(c);
  std::string why;
  EXPECT_FALSE(parses(c, &why));
  EXPECT_NE(why.find("unsupported model format version 1"), std::string::npos) << why;
  c[8] = 3;
  resealCrc(c);
  EXPECT_FALSE(parses(c));
  c = b;
  c[10] = 5;  // kind: dynamic UKF is not a GP
  resealCrc(c);
  EXPECT_FALSE(parses(c));
  c = b;
  c[17] |= 0x80;  // unknown feature flag
  resealCrc(c);
  EXPECT_FALSE(parses(c));
  c = b;
  c[17] |= 0x02;  // wrist input claimed: dims no longer match
  resealCrc(c);
  EXPECT_FALSE(parses(c));
  c = b;
  c[19] = c[18];  // both jaws on one motor
  resealCrc(c);
  EXPECT_FALSE(parses(c));
  c = b;
  c[0] = 'X';
  EXPECT_FALSE(parses(c));
}

TEST(GpModelFormat, randomisedFactorCheckRejectsEveryPerturbedEntryAndPassesIllConditionedModels) {
  const est::GpModel m = makeModel(est::EstimatorKind::kGp2, 40);
  const auto b = est::serialiseGpModel(m);
  const std::size_t d = m.features.dims();
  const std::size_t n = m.jaws[0].size();
  const std::size_t chol0 = jawOffset(m) + 8 + 8 * (5 * d + kJawScalars) + 8 * (n * d + 2 * n);
  for (std::size_t e = 0; e < n * (n + 1) / 2; ++e) {
    auto c = b;
    const double v = m.jaws[0].chol[e];
    putF64(c, chol0 + 8 * e, v + 1e-7 * std::max(1.0, std::fabs(v)));
    resealCrc(c);
    std::string why;
    ASSERT_FALSE(parses(c, &why)) << e;
    EXPECT_NE(why.find("Cholesky factor does not reproduce"), std::string::npos) << e << ": " << why;
  }
  // An ill-conditioned K (small noise, long length scales, N = 400) still passes: the tolerance is
  // rounding's.
  est::GpModel big = makeModel(est::EstimatorKind::kGp2, 400);
  est::GpTrainConfig c;
  c.optimize = false;
  c.initial = est::paperHyper(2);
  c.initial.noise_sd = 0.01;
  c.initial.length_scale = {2.0, 2.0, 0, 0};
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (auto& jaw : big.jaws) {
    std::vector<double> x, y;
    for (std::size_t i = 0; i < 400; ++i) {
      x.push_back(u(rng));
      x.push_back(u(rng));
      y.push_back(std::sin(3.0 * x[2 * i]) + x[2 * i + 1]);
    }
    jaw = est::trainJaw(x, y, 2, c);
  }
  std::string why;
  EXPECT_TRUE(parses(est::serialiseGpModel(big), &why)) << why;
}

// Fields the checksum does not make plausible: every one in the range the config and the trainer allow.
TEST(GpModelFormat, fieldsBeyondTheirRangeAreRejectedEvenWithAValidChecksum) {
  const est::GpModel m = makeModel();
  const auto b = est::serialiseGpModel(m);
  const std::size_t d = m.features.dims();
  const std::size_t margin = jawOffset(m) + 8 + 8 * (5 * d + 4);  // left jaw's range_margin
  struct Case {
    std::size_t at;
    double value;
    const char* why;
  };
  for (const Case& k : {Case{24, 1e300, "coupling coefficient"}, Case{32, -10.5, "coupling coefficient"},
                        Case{margin, 1e300, "range margin"}, Case{margin, 10.5, "range margin"},
                        Case{margin, -0.1, "range margin"}}) {
    auto c = b;
    putF64(c, k.at, k.value);
    resealCrc(c);
    std::string why;
    EXPECT_FALSE(parses(c, &why)) << k.why << " " << k.value;
    EXPECT_NE(why.find(k.why), std::string::npos) << why;
  }
  for (const double ok : {10.0, -10.0}) {  // the limits themselves are allowed
    auto c = b;
    putF64(c, 24, ok);
    resealCrc(c);
    EXPECT_TRUE(parses(c)) << ok;
  }
  auto c = b;
  c[20] = c[18];  // wrist motor = left jaw motor
  resealCrc(c);
  std::string why;
  EXPECT_FALSE(parses(c, &why));
  EXPECT_NE(why.find("the wrist motor is also a jaw motor"), std::string::npos) << why;
}

TEST(GpModelFormat, randomGarbageNeverParses) {
  std::mt19937_64 rng(7);
  const auto good = est::serialiseGpModel(makeModel(est::EstimatorKind::kGp2, 6));
  for (int t = 0; t < 2000; ++t) {
    std::vector<std::uint8_t> b(good.begin(),
                                good.begin() + static_cast<std::ptrdiff_t>(rng() % good.size()));
    for (int k = 0; k < 4; ++k)
      if (!b.empty()) b[rng() % b.size()] = static_cast<std::uint8_t>(rng());
    if (b.size() >= 16) putU32(b, 12, static_cast<std::uint32_t>(b.size()));
    if (b.size() >= 20) resealCrc(b);
    EXPECT_FALSE(parses(b));
  }
  EXPECT_FALSE(parses({}));
}

TEST(GpModelFormat, serialiseRefusesUnrepresentableModels) {
  est::GpModel m = makeModel();
  m.provenance.instrument.assign(est::kGpMaxInstrumentChars + 1, 'x');
  EXPECT_THROW((void)est::serialiseGpModel(m), std::invalid_argument);
  m = makeModel();
  m.jaws[1].alpha.pop_back();
  EXPECT_THROW((void)est::serialiseGpModel(m), std::invalid_argument);
}

TEST(GpModelFormat, maximumSizeModelFitsTheStatedBound) {
  // A model with kGpMaxPoints, every option on and the longest strings serialises within kGpModelMaxBytes.
  est::GpModel m;
  m.features.kind = est::EstimatorKind::kGp3;
  m.features.wrist_input = true;
  m.provenance.tool_version.assign(est::kGpMaxToolVersionChars, 'v');
  m.provenance.instrument.assign(est::kGpMaxInstrumentChars, 'i');
  m.provenance.source_name.assign(est::kGpMaxSourceNameChars, 's');
  const std::size_t n = est::kGpMaxPoints, d = 4;
  for (auto& j : m.jaws) {
    j.dims = d;
    j.inputs.assign(n * d, 0.0);
    j.targets.assign(n, 0.0);
    j.alpha.assign(n, 0.0);
    j.chol.assign(n * (n + 1) / 2, 0.0);
    j.probes.resize(est::kGpMaxProbes);
  }
  EXPECT_EQ(est::serialiseGpModel(m).size(), est::kGpModelMaxBytes);
}
