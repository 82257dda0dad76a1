// SPDX-License-Identifier: MIT
// GP2 run-time and training benchmarks (Google Benchmark; not a ctest). Reproduce with the commands in
// docs/performance.md. The data set is the deterministic one of tests/bench/gp_sklearn_bench.py, so the
// scikit-learn figures are on the same N = 500 points.
#include <benchmark/benchmark.h>
#include <immintrin.h>

#include <cmath>
#include <string>
#include <vector>

#include "estimators/gp_model_format.hpp"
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
void BM_GpPredictBothJawsGrid(benchmark::State& state) { predictBothJaws(state, est::GpVarianceMode::kGrid); }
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

// ---- issue 14: every variance mode at N = 250/500/1000, GP2 and GP3, and parse + load ----------------

/// GP2 (d = 2) as benchData; GP3 (d = 3) adds a golden-ratio velocity in [−2, 2] rad/s.
est::GpModel benchModel(std::size_t n, std::size_t d) {
  est::GpModel model;
  model.features.kind = d == 3 ? est::EstimatorKind::kGp3 : est::EstimatorKind::kGp2;
  est::GpTrainConfig c;
  c.optimize = false;
  c.initial = benchHyper();
  if (d == 3) c.initial.length_scale[2] = 0.8;
  for (std::size_t k = 0; k < 2; ++k) {
    std::vector<double> x2, y;
    benchData(n, k, x2, y);
    std::vector<double> x;
    for (std::size_t i = 0; i < n; ++i) {
      x.push_back(x2[2 * i]);
      x.push_back(x2[2 * i + 1]);
      if (d == 3) {
        const double v =
            -2.0 + 4.0 * std::fmod(static_cast<double>(i + 1 + 1000 * k) * 0.5698402909980532, 1.0);
        x.push_back(v);
        y[i] += 0.3 * v;
      }
    }
    model.jaws[k] = est::trainJaw(x, y, d, c);
  }
  return model;
}

/// Both jaws' predict (mean + σ) in one mode; range(0) = N, range(1) = D, range(2) = mode.
void BM_GpPredictBothJaws(benchmark::State& state) {
  const auto n = static_cast<std::size_t>(state.range(0));
  const auto d = static_cast<std::size_t>(state.range(1));
  const auto mode = static_cast<est::GpVarianceMode>(state.range(2));
  const est::GpModel model = benchModel(n, d);
  est::GpJawPredictor jaw[2];
  for (std::size_t k = 0; k < 2; ++k) {
    std::string err;
    if (!jaw[k].load(model.jaws[k], mode, err)) {
      state.SkipWithError(err.c_str());
      return;
    }
  }
  std::vector<est::GpVector> queries;
  for (int i = 0; i < 64; ++i)
    queries.push_back({-0.35 + 0.013 * i, -0.04 + 0.0012 * i, -1.9 + 0.06 * i, 0.0});
  est::GpPrediction p[2];
  std::size_t q = 0;
  for (auto _ : state) {
    const est::GpVector& x = queries[q++ & 63];
    jaw[0].predict(x, p[0]);
    jaw[1].predict(x, p[1]);
    benchmark::DoNotOptimize(p);
  }
  state.SetLabel(std::string("GP") + std::to_string(d) + " " + est::toString(mode));
  state.counters["factor_bytes"] = static_cast<double>(jaw[0].factorBytes() + jaw[1].factorBytes());
  if (mode == est::GpVarianceMode::kGrid) {
    state.counters["grid_nodes"] = static_cast<double>(jaw[0].gridNodes());
    state.counters["grid_h"] = jaw[0].gridSpacing();
    state.counters["grid_err_over_tol"] =
        jaw[0].gridCheckedErrorN() /
        (est::kGridSigmaTolerance * model.jaws[0].hyper.noise_sd * model.jaws[0].norm.output_scale_n);
  }
}

/// The mean alone, both jaws (what the O(N·D) part costs).
void BM_GpPredictMeanBothJaws(benchmark::State& state) {
  const auto n = static_cast<std::size_t>(state.range(0));
  const auto d = static_cast<std::size_t>(state.range(1));
  const est::GpModel model = benchModel(n, d);
  est::GpJawPredictor jaw[2];
  for (std::size_t k = 0; k < 2; ++k) {
    std::string err;
    if (!jaw[k].load(model.jaws[k], est::GpVarianceMode::kExact, err)) throw std::runtime_error(err);
  }
  std::size_t q = 0;
  for (auto _ : state) {
    const double i = static_cast<double>(q++ & 63);
    const est::GpVector x{-0.35 + 0.013 * i, -0.04 + 0.0012 * i, -1.9 + 0.06 * i, 0.0};
    benchmark::DoNotOptimize(jaw[0].predictMean(x) + jaw[1].predictMean(x));
  }
}

/// parseGpModel (all checks: factor, K·α = y, probes) plus both jaws' load in one mode.
void BM_GpParseAndLoad(benchmark::State& state) {
  const auto n = static_cast<std::size_t>(state.range(0));
  const auto d = static_cast<std::size_t>(state.range(1));
  const auto mode = static_cast<est::GpVarianceMode>(state.range(2));
  const std::vector<std::uint8_t> bytes = est::serialiseGpModel(benchModel(n, d));
  for (auto _ : state) {
    est::GpModel m;
    std::string err;
    if (!est::parseGpModel(bytes.data(), bytes.size(), m, err)) {
      state.SkipWithError(err.c_str());
      return;
    }
    est::GpJawPredictor jaw[2];
    for (std::size_t k = 0; k < 2; ++k) {
      if (!jaw[k].load(m.jaws[k], mode, err)) {
        state.SkipWithError(err.c_str());
        return;
      }
    }
    benchmark::DoNotOptimize(jaw);
  }
  state.SetLabel(std::string("GP") + std::to_string(d) + " " + est::toString(mode));
}

void modeArgs(benchmark::internal::Benchmark* b) {
  for (long d : {2, 3})
    for (long n : {250, 500, 1000})
      for (long mode : {0, 1, 2}) b->Args({n, d, mode});
}

}  // namespace

// Sizes of the issue-14 peer table (tools/bench-peers, which finds the modes by these names): N = 250, 500,
// 1000.
BENCHMARK(BM_GpPredictBothJawsExactF64)->Arg(250)->Arg(500)->Arg(1000)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_StreamReadFloorExactF64)->Arg(250)->Arg(500)->Arg(1000)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_GpPredictBothJawsFloat32)->Arg(250)->Arg(500)->Arg(1000)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_StreamReadFloorFloat32)->Arg(250)->Arg(500)->Arg(1000)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_GpPredictBothJawsGrid)->Arg(250)->Arg(500)->Arg(1000)->Unit(benchmark::kMicrosecond);
// Every mode, GP2 and GP3, the mean alone, and parse + load (docs/performance.md, "Constant-time σ").
BENCHMARK(BM_GpPredictBothJaws)->Apply(modeArgs)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_GpPredictMeanBothJaws)->ArgsProduct({{250, 500, 1000}, {2, 3}})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_GpParseAndLoad)->Apply(modeArgs)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_GpLogLikelihoodWithGradient)->Arg(500)->Unit(benchmark::kMillisecond);
// The starts run on threads: wall time is the figure, the process's CPU time (all threads) beside it.
BENCHMARK(BM_GpTrainOptimize5Restarts)
    ->Iterations(1)
    ->UseRealTime()
    ->MeasureProcessCPUTime()
    ->Unit(benchmark::kSecond);

BENCHMARK_MAIN();
