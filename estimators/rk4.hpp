// SPDX-License-Identifier: MIT
#pragma once
// Classical fourth-order Runge-Kutta for ẋ = f(t, x) (Butcher tableau 0 | ½ ½ | ½ 0 ½ | 1 0 0 1 ; ⅙ ⅓ ⅓ ⅙).
// The dynamic-model paper integrates its model with a 4th-order Runge-Kutta scheme inside the UKF time update
// (its section III-A, ref. [19]); the classical scheme is used here. Local error O(h⁵), global error O(h⁴)
// (tests/rk4_test.cpp measures the order). Generic over any Eigen fixed-size vector type or scalar: no
// allocation.

namespace gripforce::est {

/// One RK4 step of size h from (t, x). f(t, x) returns ẋ.
template <class State, class F>
[[nodiscard]] State rk4Step(F&& f, double t, const State& x, double h) noexcept {
  const State k1 = f(t, x);
  const State k2 = f(t + 0.5 * h, State(x + (0.5 * h) * k1));
  const State k3 = f(t + 0.5 * h, State(x + (0.5 * h) * k2));
  const State k4 = f(t + h, State(x + h * k3));
  return State(x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4));
}

/// Integrate from t over a span of `substeps` equal RK4 steps of total length dt.
template <class State, class F>
[[nodiscard]] State rk4Integrate(F&& f, double t, const State& x, double dt, int substeps) noexcept {
  const double h = dt / substeps;
  State y = x;
  for (int i = 0; i < substeps; ++i) y = rk4Step<State>(f, t + i * h, y, h);
  return y;
}

}  // namespace gripforce::est
