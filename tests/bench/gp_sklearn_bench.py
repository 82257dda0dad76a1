#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""scikit-learn side of tests/bench/gp_bench.cpp: the same N = 500 data, kernel and hyperparameters.

    /usr/bin/python3 tests/bench/gp_sklearn_bench.py

Prints the median single-sample predict(return_std=True) time for both jaws and the fit time of one jaw with
5 random restarts (the `--hyper optimize` default), as docs/performance.md reports them.
"""
import math
import statistics
import time

import numpy as np
import sklearn
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

N = 500


def bench_data(n, jaw):
    """benchData() of gp_bench.cpp, term for term."""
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


def main():
    jaws = [bench_data(N, j) for j in range(2)]
    gps = [fixed_gp(xs, y) for xs, y in jaws]
    queries = [np.array([[-1.5 + 0.05 * i, -1.4 + 0.045 * i]]) for i in range(64)]
    for gp in gps:  # warm up
        gp.predict(queries[0], return_std=True)
    times = []
    for rep in range(400):
        q = queries[rep % 64]
        t0 = time.perf_counter()
        for gp in gps:
            gp.predict(q, return_std=True)
        times.append(time.perf_counter() - t0)
    print("scikit-learn %s, numpy %s" % (sklearn.__version__, np.__version__))
    print("sklearn_predict_both_jaws_median_us %.1f" % (1e6 * statistics.median(times)))

    xs, y = jaws[0]
    kernel = ConstantKernel(0.3**2, (1e-4, 1e4)) * RBF([1.2, 1.2], (1e-2, 1e2)) + \
        WhiteKernel(0.6**2, (1e-6, 1e2))
    fits = []
    for rep in range(3):
        t0 = time.perf_counter()
        gp = GaussianProcessRegressor(kernel, alpha=0.0, normalize_y=True, n_restarts_optimizer=5,
                                      random_state=rep).fit(xs, y)
        fits.append(time.perf_counter() - t0)
    print("sklearn_fit_5_restarts_one_jaw_median_s %.3f (lml %.4f)" % (statistics.median(fits),
                                                                       gp.log_marginal_likelihood_value_))


if __name__ == "__main__":
    main()
