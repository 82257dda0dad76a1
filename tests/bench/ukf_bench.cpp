// SPDX-License-Identifier: MIT
// Dynamic-model UKF run-time benchmarks (Google Benchmark; not a ctest). docs/performance.md (## UKF) has the
// commands and the figures. `ukf_bench --callgrind-steps=N` runs N steps of the estimator inside
// runCallgrindSteps() for an instruction count with valgrind --tool=callgrind --toggle-collect.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <numbers>
#include <string>
#include <vector>

#include "estimators/dynamic_ukf.hpp"
#include "estimators/gp_estimator.hpp"
#include "estimators/gp_train.hpp"
#include "estimators/gp_ukf.hpp"
#include "estimators/rk4.hpp"

namespace est = gripforce::est;

namespace {

using State = est::JawDynamics::State;

/// 10 s of both jaws of the filter's own model under a sinusoidal drive against 1.5 N / 0.8 N, sampled at
/// 1 kHz with 16-bit encoders; deterministic (no random numbers), so every run times the same work.
std::vector<est::CycleInput> recording() {
  std::vector<est::CycleInput> rec;
  const est::JawDynamics truth;
  const double force_n[2] = {1.5, 0.8};
  State x[2];
  for (int j = 0; j < 2; ++j) x[j] << 0.2, 0.0, 0.2 * 5.0 / 3.0, 0.0, force_n[j];
  const double quantum = 2.0 * std::numbers::pi / 65536.0;
  for (int k = 0; k < 10000; ++k) {
    est::CycleInput in;
    in.dt_s = 1e-3;
    for (int j = 0; j < 2; ++j) {
      const double torque =
          -force_n[j] * 0.01 * 5.0 / 3.0 + 0.02 * std::sin(2.0 * std::numbers::pi * 0.5 * k * 1e-3 + 1.3 * j);
      const auto ode = [&, torque](double, const State& s) -> State { return truth.derivative(s, torque); };
      x[j] = est::rk4Integrate<State>(ode, 0.0, x[j], 1e-3, 20);
      in.position_rad[2 + j] = quantum * std::round(x[j](0) / quantum);
      in.torque_nm[2 + j] = torque + 2e-4 * std::sin(7919.0 * k + j);  // deterministic "noise"
    }
    rec.push_back(in);
  }
  return rec;
}

/// One step() of the dynamic UKF, both jaws: the figure the issue bounds (median ≤ 20 µs).
void BM_DynamicUkfStep(benchmark::State& state) {
  const std::vector<est::CycleInput> rec = recording();
  est::DynamicUkf ukf;
  est::CycleOutput out;
  for (std::size_t k = 0; k < 1000; ++k) ukf.step(rec[k], out);  // past the initial transient
  std::size_t k = 1000;
  for (auto _ : state) {
    ukf.step(rec[k], out);
    benchmark::DoNotOptimize(out);
    if (++k == rec.size()) k = 1000;
  }
  state.counters["substeps"] = ukf.stats(0).last_substeps;
}
BENCHMARK(BM_DynamicUkfStep);

/// Baseline in the same run: one evaluation of the jaw model's derivative. step() makes
/// 2 jaws × 11 sigma points × substeps × 4 of them.
void BM_JawDerivative(benchmark::State& state) {
  const est::JawDynamics m;
  State x;
  x << 0.3, 0.4, 0.45, -0.2, 1.2;
  double torque = -0.02;
  for (auto _ : state) {
    benchmark::DoNotOptimize(x);
    benchmark::DoNotOptimize(torque);
    State d = m.derivative(x, torque);
    benchmark::DoNotOptimize(d);
  }
}
BENCHMARK(BM_JawDerivative);

/// The square-root UKF machinery alone (sigma points, QR, Cholesky updates) on a 5-state linear model with
/// one measurement: what step() costs beyond the model evaluations, per jaw.
void BM_SquareRootUkfLinear5x1(benchmark::State& state) {
  est::SquareRootUkf<5, 1> ukf;
  (void)ukf.configure({});
  (void)ukf.reset(State::Zero(), est::Covariance<5>::Identity());
  (void)ukf.setProcessNoise(est::Covariance<5>::Identity() * 1e-4);
  (void)ukf.setMeasurementNoise(est::Covariance<1>::Constant(1e-4));
  est::Covariance<5> f = est::Covariance<5>::Identity();
  f(0, 1) = f(2, 3) = 1e-3;
  double z = 0.0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(ukf.predict([&](const State& x) -> State { return f * x; }));
    benchmark::DoNotOptimize(
        ukf.update([](const State& x) -> est::Vector<1> { return est::Vector<1>(x(0)); }, est::Vector<1>(z)));
    z = 0.9 * z + 1e-3;
  }
}
BENCHMARK(BM_SquareRootUkfLinear5x1);

/// A GP2 model of N = 500 points per jaw on deterministic jaw-like data (golden-ratio sequences), the seed's
/// hyperparameters: the GP2 and GP2UKF benchmarks below run on the same model and the same inputs.
est::GpModel gp2Model() {
  est::GpModel model;
  model.features.kind = est::EstimatorKind::kGp2;
  est::GpTrainConfig tc;
  tc.optimize = false;
  tc.initial = est::paperHyper(2);
  for (std::size_t j = 0; j < 2; ++j) {
    std::vector<double> x, y;
    for (std::size_t i = 0; i < 500; ++i) {
      const double k = static_cast<double>(i + 1 + 1000 * j);
      const double q = -0.4 + std::fmod(k * 0.6180339887498949, 1.0);
      const double tau = -0.05 + 0.1 * std::fmod(k * 0.7548776662466927, 1.0);
      x.push_back(q);
      x.push_back(tau);
      y.push_back(20.0 * std::max(0.0, q - 0.1) + 30.0 * tau);
    }
    model.jaws[j] = est::trainJaw(x, y, 2, tc);
  }
  return model;
}

std::vector<est::CycleInput> gpInputs() {
  std::vector<est::CycleInput> in(1000);
  for (std::size_t k = 0; k < in.size(); ++k) {
    for (std::size_t j = 0; j < 2; ++j) {
      in[k].position_rad[2 + j] =
          0.1 + 0.4 * std::sin(0.01 * static_cast<double>(k) + static_cast<double>(j));
      in[k].torque_nm[2 + j] = 0.03 * std::cos(0.013 * static_cast<double>(k));
    }
  }
  return in;
}

template <class E>
void runGp(benchmark::State& state, E& e) {
  const std::vector<est::CycleInput> in = gpInputs();
  est::CycleOutput out;
  std::size_t k = 0;
  for (auto _ : state) {
    e.step(in[k], out);
    benchmark::DoNotOptimize(out);
    if (++k == in.size()) k = 0;
  }
}

/// Baseline for GP2UKF: one GP2 step() (both jaws, exact variance).
void BM_Gp2Step(benchmark::State& state) {
  est::GpEstimator e;
  std::string err;
  if (!e.load(gp2Model(), est::GpVarianceMode::kExact, err)) state.SkipWithError(err.c_str());
  runGp(state, e);
}
BENCHMARK(BM_Gp2Step);

/// One GP2UKF step() (both jaws): the centre prediction of GP2 plus 4 mean-only sigma-point evaluations per
/// jaw. Goal: ≤ 2× BM_Gp2Step.
void BM_Gp2UkfStep(benchmark::State& state) {
  est::GpUkf e;
  std::string err;
  if (!e.load(gp2Model(), est::GpVarianceMode::kExact, {}, err)) state.SkipWithError(err.c_str());
  runGp(state, e);
}
BENCHMARK(BM_Gp2UkfStep);

/// Instruction-count target for callgrind: N steps after a warm-up.
[[gnu::noinline]] void runCallgrindSteps(est::DynamicUkf& ukf, const std::vector<est::CycleInput>& rec,
                                         std::size_t steps, est::CycleOutput& out) {
  for (std::size_t i = 0; i < steps; ++i) ukf.step(rec[1000 + i % (rec.size() - 1000)], out);
}

}  // namespace

int main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], "--callgrind-steps=", 18) == 0) {
      const long steps = std::strtol(argv[i] + 18, nullptr, 10);
      if (steps <= 0) {
        std::fprintf(stderr, "ukf_bench: --callgrind-steps needs a positive count\n");
        return 2;
      }
      const std::vector<est::CycleInput> rec = recording();
      est::DynamicUkf ukf;
      est::CycleOutput out;
      for (std::size_t k = 0; k < 1000; ++k) ukf.step(rec[k], out);
      runCallgrindSteps(ukf, rec, static_cast<std::size_t>(steps), out);
      std::printf("ran %ld steps; force %.3f %.3f N\n", steps, out[0].force_n, out[1].force_n);
      return 0;
    }
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
