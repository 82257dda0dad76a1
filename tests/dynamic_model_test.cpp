// SPDX-License-Identifier: MIT
#include "estimators/dynamic_model.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "estimators/rk4.hpp"
#include "support/alloc_counter.hpp"

namespace gripforce::est {
namespace {

using State = JawDynamics::State;

State movingState() {
  State x;
  // 0.3 rad of jaw, 1e-4 m of stretch, both sides moving at different speeds, 1.2 N of grip force.
  x << 0.3, 0.4, (0.3 * 5e-3 - 1e-4) / 3e-3, -0.2, 1.2;
  return x;
}

TEST(JawDynamics, tensionIsTheExponentialSpringDamperOfThePaper) {
  const JawDynamics m;
  const JawModelParams& p = m.params();
  for (double stretch : {-3e-4, -1e-6, 0.0, 2e-5, 5e-4, 2e-2}) {
    State x = movingState();
    x(JawDynamics::kLinkPos) = (x(JawDynamics::kMotorPos) * p.motor_radius_m - stretch) / p.link_radius_m;
    const double rate =
        x(JawDynamics::kMotorVel) * p.motor_radius_m - x(JawDynamics::kLinkVel) * p.link_radius_m;
    // ICRA 2016 eq. 2, as printed.
    const double expected =
        p.cable_stiffness_n_m * (std::exp(stretch) - std::exp(-stretch)) + 2.0 * p.cable_damping_n_s_m * rate;
    const JawForces f = m.forces(x);
    EXPECT_NEAR(f.stretch_m, stretch, 1e-15);
    EXPECT_NEAR(f.tension_n, expected, 1e-9 * std::max(1.0, std::abs(expected))) << stretch;
  }
}

// Energy balance of the model: with E = ½A_m q̇_m² + ½A_l q̇_l² + V(Δ), V = k_e(e^Δ + e^−Δ − 2) the cable's
// elastic energy, the force balance implies dE/dt = (Γ − F_m) q̇_m + (s L f_ex − F_l) q̇_l − 2 b_e Δ̇².
// dE/dt is taken by central finite differences along a finely integrated trajectory, so a wrong sign,
// factor or radius anywhere in the two equations of motion shows up.
TEST(JawDynamics, forceBalanceMatchesFiniteDifferenceOfEnergy) {
  const JawDynamics m;
  const JawModelParams& p = m.params();
  const double torque = -0.03;
  const auto energy = [&](const State& x) {
    const double d =
        x(JawDynamics::kMotorPos) * p.motor_radius_m - x(JawDynamics::kLinkPos) * p.link_radius_m;
    return 0.5 * p.motor_inertia_kg_m2 * x(1) * x(1) + 0.5 * p.link_inertia_kg_m2 * x(3) * x(3) +
           4.0 * p.cable_stiffness_n_m * std::sinh(0.5 * d) * std::sinh(0.5 * d);  // k_e(e^Δ + e^−Δ − 2)
  };
  const auto ode = [&](double, const State& s) -> State { return m.derivative(s, torque); };
  for (double vm : {0.4, -0.1, 0.0}) {
    State x = movingState();
    x(JawDynamics::kMotorVel) = vm;
    const double h = 1e-7;
    const State fwd = rk4Integrate<State>(ode, 0.0, x, h, 4);
    const State bwd = rk4Integrate<State>(ode, 0.0, x, -h, 4);
    const double de_dt = (energy(fwd) - energy(bwd)) / (2.0 * h);
    const JawForces f = m.forces(x);
    const double rate = x(1) * p.motor_radius_m - x(3) * p.link_radius_m;
    const double power = (torque - f.motor_friction_nm) * x(1) +
                         (f.external_torque_nm - f.link_friction_nm) * x(3) -
                         2.0 * p.cable_damping_n_s_m * rate * rate;
    EXPECT_NEAR(de_dt, power, 1e-6 * std::max(1.0, std::abs(power))) << "q̇_m " << vm;
  }
}

TEST(JawDynamics, accelerationsMatchFiniteDifferenceOfVelocities) {
  const JawDynamics m;
  const auto ode = [&](double, const State& s) -> State { return m.derivative(s, 0.02); };
  const State x = movingState();
  const double h = 1e-7;
  const State fd =
      (rk4Integrate<State>(ode, 0.0, x, h, 2) - rk4Integrate<State>(ode, 0.0, x, -h, 2)) / (2.0 * h);
  const State d = m.derivative(x, 0.02);
  for (int i = 0; i < JawDynamics::kStateDim; ++i) {
    EXPECT_NEAR(fd(i), d(i), 1e-6 * std::max(1.0, std::abs(d(i)))) << i;
  }
  EXPECT_EQ(d(JawDynamics::kForce), 0.0);  // random-walk force: no drift
}

TEST(JawDynamics, staticForceOfTorqueIsAnEquilibrium) {
  const JawDynamics m;
  const JawModelParams& p = m.params();
  for (double torque : {-0.04, -0.01, 0.0, 0.02}) {
    const double force = m.staticForceOfTorque(torque);
    const double stretch = std::asinh(torque / (2.0 * p.cable_stiffness_n_m * p.motor_radius_m));
    State x;
    x << 0.5, 0.0, (0.5 * p.motor_radius_m - stretch) / p.link_radius_m, 0.0, force;
    const State d = m.derivative(x, torque);
    EXPECT_NEAR(d(JawDynamics::kMotorVel), 0.0, 1e-9) << torque;
    EXPECT_NEAR(d(JawDynamics::kLinkVel), 0.0, 1e-9) << torque;
  }
  // Closing torque (negative, as in tools/sim) holds a positive grip force.
  EXPECT_GT(m.staticForceOfTorque(-0.03), 0.0);
  EXPECT_NEAR(m.staticForceOfTorque(-0.03), 0.03 * 3e-3 / (5e-3 * 0.01), 1e-12);
}

TEST(JawDynamics, rk4IsStableAtTheStepTheStiffnessBoundAllows) {
  for (double inertia : {2e-6, 2e-5, 2e-4}) {
    for (double coulomb_scale : {1.0, 0.0}) {
      JawModelParams p;
      p.link_inertia_kg_m2 = inertia;
      p.motor_coulomb_nm *= coulomb_scale;
      p.link_coulomb_nm *= coulomb_scale;
      const JawDynamics m(p);
      const double rho = m.stiffnessRadius();
      ASSERT_GT(rho, 0.0);
      const auto ode = [&](double, const State& s) -> State { return m.derivative(s, 0.0); };
      const auto release = [&](double h, int steps) {
        State x;
        x << 0.0, 0.0, 1e-3, 0.0, 0.0;  // a stretched cable released from rest
        for (int k = 0; k < steps && x.allFinite() && std::abs(x(3)) < 1e6; ++k)
          x = rk4Step<State>(ode, 0.0, x, h);
        return x;
      };
      const State x = release(2.0 / rho, 20000);
      EXPECT_TRUE(x.allFinite());
      EXPECT_LT(std::abs(m.forces(x).stretch_m), 1e-4) << inertia;  // relaxed, not blown up
      if (coulomb_scale == 0.0) {
        // The bound is tight, not vacuous: at twice the step (|hλ| up to 4 > 2.79) the linear model diverges.
        // (With Coulomb friction the tanh saturates and an unstable step ends in a bounded limit cycle.)
        const State y = release(4.0 / rho, 20000);
        EXPECT_FALSE(y.allFinite() && std::abs(y(3)) < 1e6) << "bound too loose for inertia " << inertia;
      }
    }
  }
}

TEST(JawDynamics, derivativeDoesNotAllocate) {
  const JawDynamics m;
  const State x = movingState();
  test::AllocationScope scope;
  State d = State::Zero();
  for (int k = 0; k < 100; ++k) d += m.derivative(x, 0.001 * k);
  EXPECT_EQ(scope.count(), 0u);
  EXPECT_TRUE(d.allFinite());
}

TEST(JawModelParams, validateNamesTheBadKey) {
  EXPECT_EQ(validateJawModelParams(JawModelParams{}), "");
  JawModelParams p;
  p.link_inertia_kg_m2 = 0.0;
  EXPECT_NE(validateJawModelParams(p).find("link_inertia_kg_m2"), std::string::npos);
  p = {};
  p.motor_coulomb_nm = std::nan("");
  EXPECT_NE(validateJawModelParams(p).find("motor_coulomb_nm"), std::string::npos);
  p = {};
  p.force_direction = 0.5;
  EXPECT_NE(validateJawModelParams(p).find("force_direction"), std::string::npos);
}

}  // namespace
}  // namespace gripforce::est
