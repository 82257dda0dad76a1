// SPDX-License-Identifier: MIT
// GP2 run-time and training benchmarks (Google Benchmark; not a ctest). Reproduce with the commands in
// docs/performance.md. The data set is the deterministic one of tests/bench/gp_sklearn_bench.py, so the
// scikit-learn figures are on the same N = 500 points.
#include <benchmark/benchmark.h>
#include <immintrin.h>

#include <cmath>
#include <string>
#include <vector>

#include "estimators/gp_predictor.hpp"
#include "estimators/gp_train.hpp"
#include "tests/bench/bench_data.hpp"

namespace est = gripforce::est;

namespace {

constexpr std::size_t kN = 500;  ///< training points per jaw where a benchmark takes no size argument

using gripforce::bench::benchData;

est::GpHyper benchHyper() {
  est::GpHyper h;
  h.length_scale = {gripforce::bench::kBenchLength[0], gripforce::bench::kBenchLength[1], 0.0, 0.0};
  h.signal_sd = gripforce::bench::kBenchSignalSd;
  h.noise_sd = gripforce::bench::kBenchNoiseSd;
  return h;
}

struct Jaws {
  est::GpJawPredictor jaw[2];
  std::vector<est::GpVector> queries;
};

Jaws makeJaws(est::GpVarianceMode mode, std::size_t n) {
  Jaws j;
  est::GpTrainConfig c;
  c.optimize = false;
  c.initial = benchHyper();
  for (std::size_t k = 0; k < 2; ++k) {
    std::vector<double> x, y;
    benchData(n, k, x, y);
    std::string err;
    if (!j.jaw[k].load(est::trainJaw(x, y, 2, c), mode, err)) throw std::runtime_error(err);
  }
  std::vector<double> q;
  gripforce::bench::benchQueries(q);
  for (std::size_t i = 0; i + 1 < q.size(); i += 2) j.queries.push_back({q[i], q[i + 1], 0.0, 0.0});
  return j;
}

void predictBothJaws(benchmark::State& state, est::GpVarianceMode mode) {
  Jaws j = makeJaws(mode, static_cast<std::size_t>(state.range(0)));
  est::GpPrediction p[2];
  std::size_t q = 0;
  for (auto _ : state) {
    const est::GpVector& x = j.queries[q++ & 63];
    j.jaw[0].predict(x, p[0]);
    j.jaw[1].predict(x, p[1]);
    benchmark::DoNotOptimize(p);
  }
  state.counters["factor_bytes"] = static_cast<double>(j.jaw[0].factorBytes() + j.jaw[1].factorBytes());
  state.counters["var_bound_n2"] = j.jaw[0].latentVarianceBound();
}

void BM_GpPredictBothJawsExactF64(benchmark::State& state) {
  predictBothJaws(state, est::GpVarianceMode::kExact);
}
void BM_GpPredictBothJawsFloat32(benchmark::State& state) {
  predictBothJaws(state, est::GpVarianceMode::kFloat32);
}

/// The memory floor: one streaming read of as many bytes as both jaws' factors, vectorised like the solve.
__attribute__((target("avx2"))) double streamSum(const double* p, std::size_t n) {
  __m256d s0 = _mm256_setzero_pd(), s1 = _mm256_setzero_pd(), s2 = _mm256_setzero_pd(),
          s3 = _mm256_setzero_pd();
  for (std::size_t i = 0; i + 16 <= n; i += 16) {
    s0 = _mm256_add_pd(s0, _mm256_loadu_pd(p + i));
    s1 = _mm256_add_pd(s1, _mm256_loadu_pd(p + i + 4));
    s2 = _mm256_add_pd(s2, _mm256_loadu_pd(p + i + 8));
    s3 = _mm256_add_pd(s3, _mm256_loadu_pd(p + i + 12));
  }
  const __m256d s = _mm256_add_pd(_mm256_add_pd(s0, s1), _mm256_add_pd(s2, s3));
  alignas(32) double out[4];
  _mm256_store_pd(out, s);
  return out[0] + out[1] + out[2] + out[3];
}

void streamFloor(benchmark::State& state, est::GpVarianceMode mode) {
  if (!__builtin_cpu_supports("avx2")) {
    state.SkipWithError("the floor kernel needs AVX2");
    return;
  }
  const Jaws j = makeJaws(mode, static_cast<std::size_t>(state.range(0)));
  const std::size_t bytes = j.jaw[0].factorBytes() + j.jaw[1].factorBytes();
  std::vector<double> buf(bytes / sizeof(double) + 16, 1e-9);
  for (auto _ : state) benchmark::DoNotOptimize(streamSum(buf.data(), buf.size()));
  state.counters["factor_bytes"] = static_cast<double>(bytes);
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) * static_cast<std::int64_t>(bytes));
}

void BM_StreamReadFloorExactF64(benchmark::State& state) { streamFloor(state, est::GpVarianceMode::kExact); }
void BM_StreamReadFloorFloat32(benchmark::State& state) { streamFloor(state, est::GpVarianceMode::kFloat32); }

void BM_GpLogLikelihoodWithGradient(benchmark::State& state) {
  std::vector<double> x, y;
  benchData(static_cast<std::size_t>(state.range(0)), 0, x, y);
  const auto norm = est::computeStandardisation(x, y, 2);
  Eigen::MatrixXd xs;
  Eigen::VectorXd ys;
  est::standardise(x, y, 2, norm, xs, ys);
  Eigen::VectorXd g;
  for (auto _ : state) benchmark::DoNotOptimize(est::logMarginalLikelihood(xs, ys, benchHyper(), &g));
}

/// One jaw's training with `--hyper optimize` defaults: the initial start plus 5 random restarts.
void BM_GpTrainOptimize5Restarts(benchmark::State& state) {
  std::vector<double> x, y;
  benchData(kN, 0, x, y);
  est::GpTrainConfig c;
  c.optimize = true;
  c.initial = est::paperHyper(2);
  c.restarts = 5;
  int evaluations = 0;
  for (auto _ : state) {
    evaluations = 0;
    const est::GpJawModel m =
        est::trainJaw(x, y, 2, c, [&](const est::GpTrainProgress&) { evaluations += 10; });
    benchmark::DoNotOptimize(m.log_marginal_likelihood);
    state.counters["lml"] = m.log_marginal_likelihood;
    state.counters["evaluations"] = evaluations;  // progress is reported every 10th evaluation
  }
}

}  // namespace

// Sizes of the issue-14 peer table (tools/bench-peers): N = 250, 500, 1000 per jaw.
BENCHMARK(BM_GpPredictBothJawsExactF64)->Arg(250)->Arg(500)->Arg(1000)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_StreamReadFloorExactF64)->Arg(250)->Arg(500)->Arg(1000)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_GpPredictBothJawsFloat32)->Arg(250)->Arg(500)->Arg(1000)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_StreamReadFloorFloat32)->Arg(250)->Arg(500)->Arg(1000)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_GpLogLikelihoodWithGradient)->Arg(500)->Unit(benchmark::kMillisecond);
// The starts run on threads: wall time is the figure, the process's CPU time (all threads) beside it.
BENCHMARK(BM_GpTrainOptimize5Restarts)
    ->Iterations(1)
    ->UseRealTime()
    ->MeasureProcessCPUTime()
    ->Unit(benchmark::kSecond);

BENCHMARK_MAIN();
