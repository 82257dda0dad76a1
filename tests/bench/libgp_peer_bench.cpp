// SPDX-License-Identifier: MIT
// The libgp peer of BM_GpPredictBothJaws* (tests/bench/gp_bench.cpp): mblum/libgp's f(x) + var(x) for both
// jaws on the same data (bench_data.hpp, standardised as est::computeStandardisation does), the same
// hyperparameters and queries. Not part of the build (libgp is not a dependency): tools/bench-peers compiles
// it against a libgp checkout given on its command line, built outside this tree.
#include <benchmark/benchmark.h>
#include <gp.h>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "tests/bench/bench_data.hpp"

namespace {

namespace bench = gripforce::bench;

struct Standardised {
  std::vector<double> mean, scale;
};

/// Population mean and SD per input (ddof = 0), as the project's training does.
Standardised standardisation(const std::vector<double>& x, std::size_t dims) {
  const std::size_t n = x.size() / dims;
  Standardised s{std::vector<double>(dims, 0.0), std::vector<double>(dims, 0.0)};
  for (std::size_t k = 0; k < dims; ++k) {
    for (std::size_t i = 0; i < n; ++i) s.mean[k] += x[i * dims + k];
    s.mean[k] /= static_cast<double>(n);
    for (std::size_t i = 0; i < n; ++i) s.scale[k] += std::pow(x[i * dims + k] - s.mean[k], 2);
    s.scale[k] = std::sqrt(s.scale[k] / static_cast<double>(n));
  }
  return s;
}

void BM_LibgpPredictBothJaws(benchmark::State& state) {
  const auto n = static_cast<std::size_t>(state.range(0));
  std::unique_ptr<libgp::GaussianProcess> gp[2];
  std::vector<double> queries[2];
  std::vector<double> q_raw;
  bench::benchQueries(q_raw);
  for (std::size_t j = 0; j < 2; ++j) {
    std::vector<double> x, y;
    bench::benchData(n, j, x, y);
    const Standardised s = standardisation(x, 2);
    gp[j] = std::make_unique<libgp::GaussianProcess>(2, "CovSum ( CovSEard, CovNoise)");
    const double loghyper[4] = {std::log(bench::kBenchLength[0]), std::log(bench::kBenchLength[1]),
                                std::log(bench::kBenchSignalSd), std::log(bench::kBenchNoiseSd)};
    gp[j]->covf().set_loghyper(loghyper);
    double y_mean = 0.0;
    for (double v : y) y_mean += v;
    y_mean /= static_cast<double>(n);
    for (std::size_t i = 0; i < n; ++i) {
      const double xi[2] = {(x[2 * i] - s.mean[0]) / s.scale[0], (x[2 * i + 1] - s.mean[1]) / s.scale[1]};
      gp[j]->add_pattern(xi, y[i] - y_mean);
    }
    for (std::size_t i = 0; i + 1 < q_raw.size(); i += 2) {
      queries[j].push_back((q_raw[i] - s.mean[0]) / s.scale[0]);
      queries[j].push_back((q_raw[i + 1] - s.mean[1]) / s.scale[1]);
    }
    benchmark::DoNotOptimize(gp[j]->f(queries[j].data()));  // libgp factors K on the first call
    benchmark::DoNotOptimize(gp[j]->var(queries[j].data()));
  }
  std::size_t q = 0;
  for (auto _ : state) {
    const std::size_t k = 2 * (q++ & 63);
    for (std::size_t j = 0; j < 2; ++j) {
      benchmark::DoNotOptimize(gp[j]->f(&queries[j][k]));
      benchmark::DoNotOptimize(gp[j]->var(&queries[j][k]));
    }
  }
}

}  // namespace

BENCHMARK(BM_LibgpPredictBothJaws)->Arg(250)->Arg(500)->Arg(1000)->Unit(benchmark::kMicrosecond);

BENCHMARK_MAIN();
