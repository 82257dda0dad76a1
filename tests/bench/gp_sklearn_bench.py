#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""scikit-learn side of tests/bench/gp_bench.cpp: the same data, kernel, hyperparameters, bounds and starts.

    /usr/bin/python3 tests/bench/gp_sklearn_bench.py                  # N = 500: predict, and the fit of one jaw
    /usr/bin/python3 tests/bench/gp_sklearn_bench.py predict --sizes 250,500,1000 [--reps 400]
    /usr/bin/python3 tests/bench/gp_sklearn_bench.py lml [--reps 20]
    /usr/bin/python3 tests/bench/gp_sklearn_bench.py fit [--reps 3] [--restarts 5]
    /usr/bin/python3 tests/bench/gp_sklearn_bench.py fit-model MODEL.json [--restarts 5]

predict: median single-sample predict(return_std=True) time for both jaws (benchData, fixed hyperparameters),
CPU and wall. lml: one log_marginal_likelihood with its gradient at N = 500, CPU.
fit: one jaw of benchData (N = 500) from the paper's point plus `--restarts` random starts (n_restarts_optimizer:
R + 1 L-BFGS-B runs, as `gripforce train --restarts R`), the bounds of est::GpHyperBounds.
fit-model: both jaws of a trained model's own training points (`gripforce inspect --json MODEL`), the same way.
Every result is one `key value ...` line (tools/bench-peers parses them).
"""
import argparse
import json
import math
import statistics
import time

import numpy as np
import sklearn
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

N = 500


def bench_data(n, jaw):
    """benchData() of tests/bench/bench_data.hpp, term for term; inputs standardised (population SD)."""
    x, y = [], []
    for i in range(n):
        k = float(i + 1 + 1000 * jaw)
        u1 = math.fmod(k * 0.6180339887498949, 1.0)
        u2 = math.fmod(k * 0.7548776662466927, 1.0)
        q = -0.4 + 1.0 * u1
        tau = -0.05 + 0.1 * u2
        x.append((q, tau))
        y.append(20.0 * max(0.0, q - 0.1) + 30.0 * tau + 0.05 * math.sin(12.9898 * k))
    x = np.array(x)
    return (x - x.mean(axis=0)) / x.std(axis=0), np.array(y)


def fixed_gp(xs, y):
    kernel = ConstantKernel(0.9**2, "fixed") * RBF([0.3, 0.5], "fixed") + WhiteKernel(0.35**2, "fixed")
    return GaussianProcessRegressor(kernel, alpha=0.0, optimizer=None, normalize_y=True).fit(xs, y)


def train_kernel(dims):
    """paperHyper and GpHyperBounds: σ_f ∈ [0.01, 100] (σ_f² ∈ [1e-4, 1e4]), ℓ ∈ [0.01, 100], σ_n ∈ [0.001, 10]."""
    return ConstantKernel(0.3**2, (1e-4, 1e4)) * RBF([1.2] * dims, (1e-2, 1e2)) + \
        WhiteKernel(0.6**2, (1e-6, 1e2))


def fit(xs, y, restarts, seed):
    t0 = time.perf_counter()
    c0 = time.process_time()
    gp = GaussianProcessRegressor(train_kernel(xs.shape[1]), alpha=0.0, normalize_y=True,
                                  n_restarts_optimizer=restarts, random_state=seed).fit(xs, y)
    return time.perf_counter() - t0, time.process_time() - c0, gp.log_marginal_likelihood_value_


def predict(sizes, reps):
    print("scikit-learn %s, numpy %s" % (sklearn.__version__, np.__version__))
    for n in sizes:
        gps = [fixed_gp(*bench_data(n, j)) for j in range(2)]
        queries = [np.array([[-1.5 + 0.05 * i, -1.4 + 0.045 * i]]) for i in range(64)]
        for gp in gps:  # warm up
            gp.predict(queries[0], return_std=True)
        times, cpus = [], []
        for rep in range(reps):
            q = queries[rep % 64]
            t0 = time.perf_counter()
            c0 = time.process_time()
            for gp in gps:
                gp.predict(q, return_std=True)
            cpus.append(time.process_time() - c0)
            times.append(time.perf_counter() - t0)
        print("sklearn_predict_both_jaws_median_us %d cpu %.2f wall %.2f" % (
            n, 1e6 * statistics.median(cpus), 1e6 * statistics.median(times)))


def lml_bench(reps):
    """One log_marginal_likelihood(θ, eval_gradient=True) at the predict benchmarks' hyperparameters."""
    xs, y = bench_data(N, 0)
    gp = GaussianProcessRegressor(train_kernel(2), alpha=0.0, normalize_y=True, optimizer=None).fit(xs, y)
    theta = np.log([0.9**2, 0.3, 0.5, 0.35**2])
    gp.log_marginal_likelihood(theta, eval_gradient=True)
    cpus = []
    for _ in range(reps):
        c0 = time.process_time()
        gp.log_marginal_likelihood(theta, eval_gradient=True)
        cpus.append(time.process_time() - c0)
    print("sklearn_lml_gradient_ms %d cpu %.2f" % (N, 1e3 * statistics.median(cpus)))


def fit_bench(reps, restarts):
    xs, y = bench_data(N, 0)
    runs = [fit(xs, y, restarts, rep) for rep in range(reps)]
    print("sklearn_fit_one_jaw_starts %d median_wall_s %.3f median_cpu_s %.3f lml %.4f" % (
        restarts + 1, statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs),
        max(r[2] for r in runs)))


def fit_model(path, restarts):
    model = json.load(open(path))
    dims = model["dims"]
    wall = cpu = 0.0
    for jaw in model["jaws"]:
        x = np.array(jaw["training_inputs"], dtype=float).reshape(-1, dims)
        y = np.array(jaw["training_targets_n"], dtype=float)
        scale = x.std(axis=0)
        scale[scale == 0] = 1.0
        w, c, lml = fit((x - x.mean(axis=0)) / scale, y, restarts, 0)
        wall += w
        cpu += c
        print("sklearn_fit_model_jaw %s n %d starts %d wall_s %.3f cpu_s %.3f lml %.4f ours_lml %.4f" % (
            jaw["jaw"], len(y), restarts + 1, w, c, lml, jaw["log_marginal_likelihood"]))
    print("sklearn_fit_model_both_jaws wall_s %.3f cpu_s %.3f" % (wall, cpu))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd")
    p = sub.add_parser("predict")
    p.add_argument("--sizes", default="500")
    p.add_argument("--reps", type=int, default=400)
    f = sub.add_parser("fit")
    f.add_argument("--reps", type=int, default=3)
    f.add_argument("--restarts", type=int, default=5)
    g = sub.add_parser("lml")
    g.add_argument("--reps", type=int, default=20)
    m = sub.add_parser("fit-model")
    m.add_argument("model")
    m.add_argument("--restarts", type=int, default=5)
    a = ap.parse_args()
    if a.cmd == "predict":
        predict([int(s) for s in a.sizes.split(",")], a.reps)
    elif a.cmd == "fit":
        fit_bench(a.reps, a.restarts)
    elif a.cmd == "lml":
        lml_bench(a.reps)
    elif a.cmd == "fit-model":
        fit_model(a.model, a.restarts)
    else:
        predict([N], 400)
        fit_bench(3, 5)


if __name__ == "__main__":
    main()
