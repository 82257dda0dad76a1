// SPDX-License-Identifier: MIT
// tools/dynamic_identification: the Savitzky–Golay derivatives, and stage 1 of `gripforce identify` on data
// generated with the filter's own model (estimators/dynamic_model.hpp, JawDynamics) under known parameters.
#include "tools/dynamic_identification.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "estimators/rk4.hpp"

namespace gripforce::cli {
namespace {

constexpr double kPi = 3.14159265358979323846;

/// The parameters the data are made with: the nominal jaw with other friction, inertia and contact lever.
est::JawModelParams trueParams() {
  est::JawModelParams p;
  p.motor_inertia_kg_m2 = 8e-5;
  p.motor_coulomb_nm = 0.006;
  p.link_coulomb_nm = 0.00144;  // the nominal motor:jaw split (0.01 : 0.0024), scaled by 0.6
  p.motor_viscous_nm_s = 3e-3;
  p.link_viscous_nm_s = 3.675e-4;  // the nominal split, scaled by 1.5
  p.contact_lever_m = 0.012;
  return p;
}

struct Generated {
  JawSeries series;
  double coupling = 0.0;
};

/// `seconds` of a jaw on a PD position loop tracking two sines, gripped by a force f(t) ≥ 0 that does not
/// depend on the motion, the wrist motor moving by ψ(t) (the recorded q_m is the model's q_c + c ψ),
/// torque and force recorded with noise. With `still`, the reference is constant.
Generated generate(const est::JawModelParams& p, double seconds, double coupling, double force_scale,
                   bool still = false) {
  const est::JawDynamics model(p);
  const double dt = 1e-3;
  const int substeps = static_cast<int>(std::ceil(dt * model.stiffnessRadius() / 2.0));
  std::mt19937_64 rng(7);
  std::normal_distribution<double> torque_noise(0.0, 1.5e-3), force_noise(0.0, 0.05);
  est::JawDynamics::State x = est::JawDynamics::State::Zero();
  const double rho = p.motor_radius_m / p.link_radius_m;
  const double inertia = p.motor_inertia_kg_m2 + rho * rho * p.link_inertia_kg_m2;
  const double w = 2.0 * kPi * 15.0;
  const double kp = inertia * w * w, kd = 2.0 * 0.7 * w * inertia;
  Generated g;
  g.coupling = coupling;
  g.series.period_s = dt;
  double integral = 0.0;
  for (int k = 0; k < static_cast<int>(seconds / dt); ++k) {
    const double t = k * dt;
    const double ref = still ? 0.1 : 0.5 * std::sin(2 * kPi * 0.7 * t) + 0.15 * std::sin(2 * kPi * 2.3 * t);
    const double force = force_scale * std::max(0.0, 3.0 * std::sin(2 * kPi * 0.21 * t) + 1.0);
    const double wrist = 0.3 * std::sin(2 * kPi * 0.37 * t);
    x(est::JawDynamics::kForce) = force;
    const double err = ref - x(est::JawDynamics::kMotorPos);
    integral += err * dt;
    const double torque = kp * err + kp * 20.0 * integral - kd * x(est::JawDynamics::kMotorVel);
    g.series.motor_rad.push_back(x(est::JawDynamics::kMotorPos) + coupling * wrist);
    g.series.wrist_rad.push_back(wrist);
    g.series.torque_nm.push_back(torque + torque_noise(rng));
    g.series.force_n.push_back(force + force_noise(rng));
    const auto ode = [&model, torque](double, const est::JawDynamics::State& s) {
      return model.derivative(s, torque);
    };
    x = est::rk4Integrate<est::JawDynamics::State>(ode, 0.0, x, dt, substeps);
  }
  return g;
}

TEST(SavitzkyGolay, exactOnAQuadratic) {
  std::vector<double> y;
  const double period = 2e-3;
  for (int i = 0; i < 40; ++i) {
    const double t = i * period;
    y.push_back(1.5 - 2.0 * t + 30.0 * t * t);
  }
  const SavitzkyGolay sg = savitzkyGolay(y, 5, period);
  for (int i = 5; i < 35; ++i) {
    const double t = i * period;
    EXPECT_NEAR(sg.value[static_cast<std::size_t>(i)], y[static_cast<std::size_t>(i)], 1e-12);
    EXPECT_NEAR(sg.first[static_cast<std::size_t>(i)], -2.0 + 60.0 * t, 1e-9);
    EXPECT_NEAR(sg.second[static_cast<std::size_t>(i)], 60.0, 1e-6);
  }
  EXPECT_EQ(sg.value[4], 0.0);  // windows that leave the signal: not computed
}

TEST(DynamicIdentification, recoversKnownParametersFromJawDynamics) {
  const est::JawModelParams truth = trueParams();
  const Generated g = generate(truth, 40.0, 0.4, 1.0);
  const est::JawModelParams nominal;  // the fit starts from the defaults (other friction, lever, inertia)
  const LinearFitResult fit = fitJawModel(std::span<const JawSeries>(&g.series, 1), nominal);
  const double rho = nominal.motor_radius_m / nominal.link_radius_m;
  // The lever and the coupling are what the force estimate rests on: tight.
  EXPECT_NEAR(fit.params.contact_lever_m, truth.contact_lever_m, 0.02 * truth.contact_lever_m);
  EXPECT_EQ(fit.params.force_direction, 1.0);
  EXPECT_NEAR(fit.coupling, 0.4, 0.01);
  // Friction at the motor (motor + reflected jaw): 10 %.
  const double coulomb_true = truth.motor_coulomb_nm + rho * truth.link_coulomb_nm;
  const double coulomb_fit = fit.params.motor_coulomb_nm + rho * fit.params.link_coulomb_nm;
  EXPECT_NEAR(coulomb_fit, coulomb_true, 0.1 * coulomb_true);
  const double viscous_true = truth.motor_viscous_nm_s + rho * rho * truth.link_viscous_nm_s;
  const double viscous_fit = fit.params.motor_viscous_nm_s + rho * rho * fit.params.link_viscous_nm_s;
  EXPECT_NEAR(viscous_fit, viscous_true, 0.1 * viscous_true);
  // Inertia: the position loop excites it least; 30 %.
  EXPECT_NEAR(fit.params.motor_inertia_kg_m2, truth.motor_inertia_kg_m2, 0.3 * truth.motor_inertia_kg_m2);
  // Standard errors: positive, and the truth within 5 of them for the lever (they are not decorative).
  ASSERT_GE(fit.quantities.size(), 7u);
  for (const FittedQuantity& q : fit.quantities) {
    if (q.at_bound) continue;
    EXPECT_GT(q.se, 0.0) << q.name;
  }
  const FittedQuantity& lever = fit.quantities[5];
  EXPECT_EQ(lever.name, "contact_lever_m");
  EXPECT_LT(std::abs(lever.value - truth.contact_lever_m), 5.0 * lever.se + 1e-4 * truth.contact_lever_m);
  EXPECT_GT(fit.residual_rms_nm, 0.0);
  EXPECT_LT(fit.residual_rms_nm, 0.2 * fit.torque_rms_nm);
}

TEST(DynamicIdentification, fixedCouplingIsKeptAndANegativeForceDirectionIsFound) {
  est::JawModelParams truth = trueParams();
  truth.force_direction = -1.0;
  const Generated g = generate(truth, 30.0, 0.0, -1.0);  // the force pushes towards −q_l: f ≤ 0 in the log
  IdentifyOptions o;
  o.fit_coupling = false;
  o.coupling = 0.0;
  const LinearFitResult fit = fitJawModel(std::span<const JawSeries>(&g.series, 1), est::JawModelParams{}, o);
  EXPECT_EQ(fit.coupling, 0.0);
  // The sensor reads f ≤ 0 where the torque says "gripping": Γ = −ρ s L f gives s = −1.
  EXPECT_EQ(fit.params.force_direction, -1.0);
  EXPECT_NEAR(fit.params.contact_lever_m, truth.contact_lever_m, 0.02 * truth.contact_lever_m);
}

TEST(DynamicIdentification, refusesAZeroForce) {
  Generated g = generate(trueParams(), 10.0, 0.0, 1.0);
  for (double& f : g.series.force_n) f = 0.0;
  try {
    (void)fitJawModel(std::span<const JawSeries>(&g.series, 1), est::JawModelParams{});
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("force is 0 throughout"), std::string::npos) << e.what();
  }
}

TEST(DynamicIdentification, refusesTooFewMovingCycles) {
  const Generated g = generate(trueParams(), 10.0, 0.0, 1.0, /*still=*/true);
  try {
    (void)fitJawModel(std::span<const JawSeries>(&g.series, 1), est::JawModelParams{});
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("too few moving cycles"), std::string::npos) << e.what();
  }
}

TEST(DynamicIdentification, refusesASingularRegressor) {
  // The motor turns at one constant speed: the Coulomb and viscous columns are both constant, so collinear.
  JawSeries s;
  for (int i = 0; i < 5000; ++i) {
    s.motor_rad.push_back(1.0 * i * s.period_s);
    s.wrist_rad.push_back(0.0);
    s.force_n.push_back(2.0 + std::sin(2 * kPi * 0.5 * i * s.period_s));
    s.torque_nm.push_back(0.012 - 0.0167 * s.force_n.back());
  }
  IdentifyOptions o;
  o.fit_coupling = false;
  try {
    const LinearFitResult fit = fitJawModel(std::span<const JawSeries>(&s, 1), est::JawModelParams{}, o);
    FAIL() << "no exception, condition " << fit.condition;
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("singular regressor"), std::string::npos) << e.what();
  }
}

TEST(DynamicIdentification, refusesTooShortSeries) {
  JawSeries s;
  s.motor_rad.assign(30, 0.0);
  s.wrist_rad.assign(30, 0.0);
  s.torque_nm.assign(30, 0.0);
  s.force_n.assign(30, 1.0);
  EXPECT_THROW((void)fitJawModel(std::span<const JawSeries>(&s, 1), est::JawModelParams{}),
               std::runtime_error);
}

}  // namespace
}  // namespace gripforce::cli
