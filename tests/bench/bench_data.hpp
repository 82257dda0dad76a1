// SPDX-License-Identifier: MIT
#pragma once
// The benchmarks' GP2 data set, one definition for tests/bench/gp_bench.cpp and the libgp peer program of
// tools/bench-peers (tests/bench/libgp_peer_bench.cpp); tests/bench/gp_sklearn_bench.py reproduces it term
// for term.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

namespace gripforce::bench {

/// Jaw-like data without a random generator: golden-ratio sequences. Inputs (q, τ) row-major, n points.
inline void benchData(std::size_t n, std::size_t jaw, std::vector<double>& x, std::vector<double>& y) {
  x.clear();
  y.clear();
  for (std::size_t i = 0; i < n; ++i) {
    const double k = static_cast<double>(i + 1 + 1000 * jaw);
    const double u1 = std::fmod(k * 0.6180339887498949, 1.0);
    const double u2 = std::fmod(k * 0.7548776662466927, 1.0);
    const double q = -0.4 + 1.0 * u1;
    const double tau = -0.05 + 0.1 * u2;
    x.push_back(q);
    x.push_back(tau);
    y.push_back(20.0 * std::max(0.0, q - 0.1) + 30.0 * tau + 0.05 * std::sin(12.9898 * k));
  }
}

/// The fixed hyperparameters of the predict benchmarks (standardised space): ℓ = (0.3, 0.5), σ_f = 0.9,
/// σ_n = 0.35.
inline constexpr double kBenchLength[2] = {0.3, 0.5};
inline constexpr double kBenchSignalSd = 0.9;
inline constexpr double kBenchNoiseSd = 0.35;

/// The 64 query points, raw inputs (q, τ), cycled through by every predict benchmark.
inline void benchQueries(std::vector<double>& q) {
  q.clear();
  for (int i = 0; i < 64; ++i) {
    q.push_back(-0.35 + 0.013 * i);
    q.push_back(-0.04 + 0.0012 * i);
  }
}

}  // namespace gripforce::bench
