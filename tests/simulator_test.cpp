// SPDX-License-Identifier: MIT
// The gripper simulator (tools/sim/): physics laws, determinism, log format and units, scenario behaviour
// against the seed experiment's ranges, and convergence of the integrator step.
#include <gtest/gtest.h>

#include <unistd.h>
#include "support/temp_dir.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "drivers/candump_log.hpp"
#include "drivers/protocol.hpp"
#include "tools/sim/gripper_model.hpp"
#include "tools/sim/recording_writer.hpp"
#include "tools/sim/simulator.hpp"

namespace sim = gripforce::cli::sim;
namespace drv = gripforce::drv;
namespace fs = std::filesystem;

namespace {

using gripforce::test::TempDir;

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

sim::SimConfig config(sim::Scenario scenario, double duration_s, std::uint64_t seed = 1) {
  sim::SimConfig c;
  c.scenario = scenario;
  c.duration_s = duration_s;
  c.seed = seed;
  return c;
}

/// Grasps: maximal runs of cycles with a true force above 0.02 N on either jaw; returns each run's peak.
std::vector<double> graspPeaks(const std::vector<sim::SimSample>& samples) {
  std::vector<double> peaks;
  double peak = 0.0;
  for (const sim::SimSample& s : samples) {
    const double f = std::max(s.true_force_n[0], s.true_force_n[1]);
    if (f > 0.02) {
      peak = std::max(peak, f);
    } else if (peak > 0.0) {
      peaks.push_back(peak);
      peak = 0.0;
    }
  }
  return peaks;
}

}  // namespace

// --- physics ---------------------------------------------------------------------------------------------

TEST(GripperModel, cableTensionFollowsTheExponentialSpringDamper) {
  const sim::GripperParams p = sim::GripperParams::nominal();
  const sim::GripperModel model(p);
  sim::State x{};
  const sim::JointParams& roll = p.joint[sim::kRoll];
  // Roll capstan ahead by a 0.2 mm and 2 mm stretch, at rest: γ = k_e (e^Δ − e^−Δ) (ICRA 2016 eq. 2).
  for (const double stretch_m : {2e-4, 2e-3, 2e-2}) {
    x[0] = stretch_m / roll.motor_radius_m;
    const double expected = p.cable_stiffness_n_m * (std::exp(stretch_m) - std::exp(-stretch_m));
    EXPECT_NEAR(model.outputs(x).cable_tension_n[sim::kRoll], expected, 1e-12 * expected) << stretch_m;
  }
  // Damping: stretch rate Δ̇ = r_m q̇_m adds 2 b_e Δ̇.
  x[0] = 0.0;
  x[1] = 0.1;
  EXPECT_NEAR(model.outputs(x).cable_tension_n[sim::kRoll],
              2.0 * p.cable_damping_n_s_m * roll.motor_radius_m * 0.1, 1e-12);
}

TEST(GripperModel, restStateWithoutTorqueIsAnEquilibrium) {
  sim::GripperParams p = sim::GripperParams::nominal();
  p.tube.present = false;
  const sim::GripperModel model(p);
  const sim::State x = model.restState({0.3, -0.5, 1.0, -0.2});
  sim::State dx{};
  model.derivative(x, {}, dx);
  for (double d : dx) EXPECT_NEAR(d, 0.0, 1e-9);
  for (double t : model.outputs(x).cable_tension_n) EXPECT_NEAR(t, 0.0, 1e-9);
}

TEST(GripperModel, wristMotionCouplesIntoTheJawCables) {
  const sim::GripperParams p = sim::GripperParams::nominal();
  const sim::GripperModel model(p);
  // Turning only the wrist stretches the jaw cables; the capstan must shift by c·ψ to relieve them.
  sim::State x = model.restState({0.0, 0.0, 0.9, 0.9});
  x[4 * sim::kWrist + 2] = 0.4;  // wrist link angle
  const auto o = model.outputs(x);
  EXPECT_LT(o.cable_tension_n[sim::kJawLeft], -1.0) << "the wrist turn must load the left jaw cable";
  const sim::State relieved = model.restState({0.0, 0.4, 0.9, 0.9});
  EXPECT_NEAR(relieved[4 * sim::kJawLeft], x[4 * sim::kJawLeft] + 0.4 * p.joint[sim::kJawLeft].wrist_coupling,
              1e-12);
  EXPECT_NEAR(model.outputs(relieved).cable_tension_n[sim::kJawLeft], 0.0, 1e-9);
}

TEST(GripperModel, tubeForceIsZeroOpenAndGrowsNonlinearlyWithCompression) {
  const sim::GripperParams p = sim::GripperParams::nominal();
  const sim::GripperModel model(p);
  auto force_at = [&](double jaw_rad) { return model.outputs(model.restState({0, 0, jaw_rad, jaw_rad})); };
  EXPECT_EQ(force_at(0.9).contact_force_n, 0.0);
  const auto a = force_at(0.45), b = force_at(0.40);
  ASSERT_GT(a.compression_m, 0.0);
  EXPECT_NEAR(a.contact_force_n, p.tube.stiffness_n_m_pow * std::pow(a.compression_m, 1.5), 1e-9);
  // Stiffening: force per compression grows with compression (n = 1.5 > 1).
  EXPECT_GT(b.contact_force_n / b.compression_m, a.contact_force_n / a.compression_m);
  // Asymmetric contact: d_R > d_L, so the right sensor reads more.
  EXPECT_GT(a.sensor_force_n[1], a.sensor_force_n[0]);
}

// --- determinism and format ------------------------------------------------------------------------------

TEST(Simulator, sameSeedGivesIdenticalLogBytes) {
  TempDir dir;
  sim::RecordingStats stats;
  std::string error;
  const sim::SimConfig c = config(sim::Scenario::kGrip, 3.0, 42);
  ASSERT_TRUE(sim::writeRecording(c, {dir.file("a.log")}, stats, error)) << error;
  ASSERT_TRUE(sim::writeRecording(c, {dir.file("b.log")}, stats, error)) << error;
  ASSERT_TRUE(sim::writeRecording(config(sim::Scenario::kGrip, 3.0, 43), {dir.file("c.log")}, stats, error))
      << error;
  const std::string a = slurp(dir.file("a.log"));
  ASSERT_FALSE(a.empty());
  EXPECT_EQ(a, slurp(dir.file("b.log")));
  EXPECT_EQ(slurp(dir.file("a.log.truth.csv")), slurp(dir.file("b.log.truth.csv")));
  EXPECT_NE(a, slurp(dir.file("c.log"))) << "another seed must give another recording";
}

TEST(Simulator, logHasFiveFramesPerCycleWithWrappingSequenceAndTimestamps) {
  TempDir dir;
  sim::RecordingOptions options{dir.file("r.log"), "vcan1", 1'234'000'000};
  sim::RecordingStats stats;
  std::string error;
  ASSERT_TRUE(sim::writeRecording(config(sim::Scenario::kFree, 0.6), options, stats, error)) << error;
  const auto records = drv::readCandumpLog(options.log_path);
  ASSERT_EQ(stats.cycles, 600u);
  ASSERT_EQ(records.size(), 600u * 5);
  const drv::Codec codec;
  for (std::size_t k = 0; k < 600; ++k) {
    for (std::size_t i = 0; i < 5; ++i) {
      const auto& r = records[5 * k + i];
      ASSERT_EQ(r.ifaceName(), "vcan1");
      ASSERT_EQ(r.frame.time_us,
                1'234'000'000 + static_cast<std::int64_t>(k) * 1000 + static_cast<std::int64_t>(i) * 125);
      if (i < 4) {
        ASSERT_EQ(r.frame.id, 0x110u + i);
        drv::MotorFeedback m;
        ASSERT_EQ(codec.decodeMotor(r.frame, m), drv::DecodeStatus::kOk);
        ASSERT_EQ(m.sequence, k % 256) << "cycle " << k;
        ASSERT_EQ(m.status, drv::motor_status::kEnabled);
      } else {
        ASSERT_EQ(r.frame.id, 0x300u);
        drv::SensorForce f;
        ASSERT_EQ(codec.decodeSensor(r.frame, f), drv::DecodeStatus::kOk);
        ASSERT_EQ(f.sequence, k % 256);
      }
    }
  }
}

TEST(Simulator, loggedValuesAreTheTruthInSiUnitsPlusTheModelledSensorErrors) {
  TempDir dir;
  const sim::SimConfig c = config(sim::Scenario::kGrip, 4.0, 5);
  sim::RecordingStats stats;
  std::string error;
  ASSERT_TRUE(sim::writeRecording(c, {dir.file("u.log")}, stats, error)) << error;
  const auto records = drv::readCandumpLog(dir.file("u.log"));
  // The truth CSV: header with units, then one row per cycle.
  std::ifstream csv(dir.file("u.log.truth.csv"));
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header.rfind("time_s,seq,q_m_roll_rad,", 0), 0u) << header;
  EXPECT_NE(header.find("tau_jaw_l_nm"), std::string::npos);
  EXPECT_NE(header.find("force_true_l_n,force_true_r_n,force_meas_l_n,force_meas_r_n"), std::string::npos);
  const double step_rad = 2.0 * 3.14159265358979323846 / c.measurement.encoder_counts_per_rev;
  const drv::Codec codec;
  std::string line;
  std::size_t k = 0;
  double torque_err_sq = 0.0;
  std::size_t torque_n = 0;
  while (std::getline(csv, line)) {
    std::vector<double> v;
    std::stringstream ss(line);
    for (std::string field; std::getline(ss, field, ',');) v.push_back(std::stod(field));
    ASSERT_EQ(v.size(), 19u) << line;
    ASSERT_NEAR(v[0], 1e-3 * static_cast<double>(k), 1e-9);
    for (std::size_t m = 0; m < 4; ++m) {
      drv::MotorFeedback fb;
      ASSERT_EQ(codec.decodeMotor(records[5 * k + m].frame, fb), drv::DecodeStatus::kOk);
      // Encoder quantisation (rounding: half a count) plus the protocol's 1 µrad step.
      ASSERT_NEAR(fb.position_rad, v[2 + m], 0.5 * step_rad + 1e-6) << "cycle " << k << " motor " << m;
      torque_err_sq += (fb.torque_nm - v[6 + m]) * (fb.torque_nm - v[6 + m]);
      ++torque_n;
    }
    drv::SensorForce f;
    ASSERT_EQ(codec.decodeSensor(records[5 * k + 4].frame, f), drv::DecodeStatus::kOk);
    EXPECT_NEAR(f.force_n[0], v[16], 0.6e-3);  // logged measured force = CSV measured force (1 mN step)
    EXPECT_NEAR(f.force_n[1], v[17], 0.6e-3);
    ++k;
  }
  EXPECT_EQ(k, stats.cycles);
  const double torque_sd = std::sqrt(torque_err_sq / static_cast<double>(torque_n));
  EXPECT_NEAR(torque_sd, c.measurement.torque_noise_sd_nm, 0.1 * c.measurement.torque_noise_sd_nm)
      << "the logged torque is the applied torque plus current-sensing noise";
}

TEST(Simulator, saturatingValueIsRefusedNotClipped) {
  sim::SimSample s;
  s.measured_torque_nm[2] = 1.0;  // the torque field holds ±0.327 N·m
  std::array<drv::CanFrame, sim::kFramesPerCycle> frames{};
  EXPECT_FALSE(sim::encodeCycle(s, drv::Codec{}, 0, frames));
  s.measured_torque_nm[2] = 0.1;
  EXPECT_TRUE(sim::encodeCycle(s, drv::Codec{}, 0, frames));
}

// --- scenarios -------------------------------------------------------------------------------------------

TEST(Simulator, freeScenarioHasExactlyZeroTrueForceAndOnlySensorNoise) {
  const sim::SimConfig c = config(sim::Scenario::kFree, 40.0, 3);
  const auto samples = sim::simulate(c);
  double sum = 0.0, sum_sq = 0.0, jaw_min = 10.0, jaw_max = -10.0;
  for (const sim::SimSample& s : samples) {
    ASSERT_EQ(s.true_force_n[0], 0.0);
    ASSERT_EQ(s.true_force_n[1], 0.0);
    ASSERT_EQ(s.contact_force_n, 0.0);
    // The jaws never touch each other: positive opening d_L sin θ_L + d_R sin θ_R.
    ASSERT_GT(9.0 * std::sin(s.link_position_rad[2]) + 10.5 * std::sin(s.link_position_rad[3]), 0.5)
        << s.time_s;
    for (const double m : s.measured_force_n) {
      sum += m;
      sum_sq += m * m;
    }
    jaw_min = std::min({jaw_min, s.link_position_rad[2], s.link_position_rad[3]});
    jaw_max = std::max({jaw_max, s.link_position_rad[2], s.link_position_rad[3]});
  }
  const double n = 2.0 * static_cast<double>(samples.size());
  const double sd = std::sqrt(sum_sq / n - (sum / n) * (sum / n));
  // Gaussian 0.05 N plus rare 0.15–0.55 N spikes (ICRA 2016 Table I: SD 0.050–0.053 N).
  EXPECT_GT(sd, 0.048);
  EXPECT_LT(sd, 0.056);
  EXPECT_NEAR(sum / n, 0.0, 0.005);
  // Free motion uses the seed's jaw range (−0.87 … 1.39 rad) widely.
  EXPECT_GE(jaw_min, -0.87);
  EXPECT_LE(jaw_max, 1.39);
  EXPECT_LT(jaw_min, -0.3);
  EXPECT_GT(jaw_max, 1.0);
}

TEST(Simulator, gripScenarioForcesAndMotionStayInTheSeedRanges) {
  for (const std::uint64_t seed : {1u, 2u}) {
    const auto samples = sim::simulate(config(sim::Scenario::kGrip, 60.0, seed));
    double f_max = 0.0, lr_diff = 0.0, wrist_min = 10, wrist_max = -10;
    std::vector<double> jaw_speed, wrist_speed;
    for (const sim::SimSample& s : samples) {
      for (std::size_t j = 0; j < 2; ++j) {
        ASSERT_GE(s.true_force_n[j], 0.0);
        ASSERT_LE(s.true_force_n[j], 4.0) << "seed " << seed << " t " << s.time_s;
        f_max = std::max(f_max, s.true_force_n[j]);
      }
      lr_diff = std::max(lr_diff, std::abs(s.true_force_n[0] - s.true_force_n[1]));
      for (std::size_t j = 2; j < 4; ++j) {
        ASSERT_GE(s.link_position_rad[j], -0.87);
        ASSERT_LE(s.link_position_rad[j], 1.39);
        jaw_speed.push_back(std::abs(s.link_velocity_rad_s[j]));
      }
      ASSERT_LE(std::abs(s.link_position_rad[sim::kWrist]), 0.87);
      wrist_speed.push_back(std::abs(s.link_velocity_rad_s[sim::kWrist]));
      wrist_min = std::min(wrist_min, s.link_position_rad[sim::kWrist]);
      wrist_max = std::max(wrist_max, s.link_position_rad[sim::kWrist]);
    }
    // Speeds: the references stay below the seed's limits (speed_margin); the real jaws add tracking error
    // and the tube's spring-back on release, so the limit holds for 99.9 % of samples and within 25 % always.
    auto percentile = [](std::vector<double> v, double q) {
      std::sort(v.begin(), v.end());
      return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
    };
    EXPECT_LE(percentile(jaw_speed, 0.999), 0.57) << "seed " << seed;
    EXPECT_LE(percentile(jaw_speed, 1.0), 1.25 * 0.57) << "seed " << seed;
    EXPECT_LE(percentile(wrist_speed, 0.999), 0.75) << "seed " << seed;
    EXPECT_LE(percentile(wrist_speed, 1.0), 1.25 * 0.75) << "seed " << seed;
    EXPECT_GT(percentile(jaw_speed, 1.0), 0.4) << "the jaws move near the seed's speed";
    const auto peaks = graspPeaks(samples);
    EXPECT_GE(peaks.size(), 6u) << "repeated grasps, seed " << seed;
    EXPECT_GT(f_max, 1.5) << "grasps must reach well into the 0–4 N range";
    EXPECT_GT(lr_diff, 0.1) << "asymmetric contact: left and right forces differ";
    EXPECT_GT(wrist_max - wrist_min, 1.0) << "the wrist moves across its range";
    for (const sim::SimSample& s : samples) {
      ASSERT_LE(std::abs(s.reference_rad[sim::kWrist]), 0.87);
      ASSERT_GE(std::min(s.reference_rad[2], s.reference_rad[3]), -0.87);
      ASSERT_LE(std::max(s.reference_rad[2], s.reference_rad[3]), 1.39);
    }
  }
}

TEST(Simulator, noWristHoldsTheWristStill) {
  sim::SimConfig c = config(sim::Scenario::kGrip, 10.0);
  c.wrist_motion = false;
  for (const sim::SimSample& s : sim::simulate(c)) {
    ASSERT_EQ(s.reference_rad[sim::kWrist], 0.0);
    // Only the grasp's reaction through the coupled jaw cables moves it, against the wrist's position loop.
    ASSERT_LT(std::abs(s.link_position_rad[sim::kWrist]), 0.05) << s.time_s;
  }
}

TEST(Simulator, freeStartIsTheSameOpenSweepForEverySeedThenGrasps) {
  sim::SimConfig c1 = config(sim::Scenario::kGrip, 12.0), c2 = c1;
  c1.free_start_s = c2.free_start_s = 4.0;
  c2.seed = c1.seed + 7;
  const auto a = sim::simulate(c1);
  const auto b = sim::simulate(c2);
  double peak_after = 0.0, jaw_min = 10.0, jaw_max = -10.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (a[i].time_s < 4.0) {
      ASSERT_EQ(a[i].true_force_n[0], 0.0) << a[i].time_s;  // clear of the tube
      ASSERT_EQ(a[i].true_force_n[1], 0.0) << a[i].time_s;
      ASSERT_EQ(a[i].reference_rad, b[i].reference_rad) << "the routine depends on no seed";
      ASSERT_EQ(a[i].reference_rad[sim::kWrist], 0.0);
      jaw_min = std::min(jaw_min, a[i].reference_rad[sim::kJawLeft]);
      jaw_max = std::max(jaw_max, a[i].reference_rad[sim::kJawLeft]);
    } else {
      peak_after = std::max(peak_after, a[i].true_force_n[0]);
    }
  }
  EXPECT_NEAR(jaw_min, 0.8, 0.05);  // both ways between the two open poses
  EXPECT_NEAR(jaw_max, 1.2, 0.05);
  EXPECT_GT(peak_after, 0.2) << "grasps follow the routine";
}

TEST(Simulator, torqueOffsetShiftsOnlyTheReportedTorque) {
  const sim::SimConfig nominal = config(sim::Scenario::kGrip, 3.0);
  sim::SimConfig shifted = nominal;
  shifted.measurement.torque_offset_nm = 0.004;
  const auto a = sim::simulate(nominal);
  const auto b = sim::simulate(shifted);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i].applied_torque_nm, b[i].applied_torque_nm) << "the physics is unchanged";
    ASSERT_EQ(a[i].true_force_n, b[i].true_force_n);
    for (std::size_t j = 0; j < sim::kJoints; ++j)
      ASSERT_NEAR(b[i].measured_torque_nm[j] - a[i].measured_torque_nm[j], 0.004, 1e-12);
  }
}

TEST(Simulator, frictionAndTubeOverridesChangeThePhysicsNotThePlanOrTheNoise) {
  const sim::SimConfig nominal = config(sim::Scenario::kGrip, 8.0);
  sim::SimConfig changed = nominal;
  changed.friction_scale = 2.0;
  changed.lubrication = 3.0;
  changed.tube_stiffness_scale = 1.5;
  const auto a = sim::simulate(nominal);
  const auto b = sim::simulate(changed);
  ASSERT_EQ(a.size(), b.size());
  double torque_diff = 0.0, force_diff = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i].reference_rad, b[i].reference_rad) << "the motion plan depends only on the seed";
    ASSERT_NEAR(a[i].measured_force_n[0] - a[i].true_force_n[0],
                b[i].measured_force_n[0] - b[i].true_force_n[0], 1e-12)
        << "the sensor noise draws depend only on the seed";
    torque_diff = std::max(torque_diff, std::abs(a[i].applied_torque_nm[2] - b[i].applied_torque_nm[2]));
    force_diff = std::max(force_diff, std::abs(a[i].true_force_n[0] - b[i].true_force_n[0]));
  }
  EXPECT_GT(torque_diff, 1e-3);
  EXPECT_GT(force_diff, 0.05);
}

TEST(Simulator, halvingTheIntegratorStepChangesForcesByLessThanOneMillinewton) {
  sim::SimConfig coarse = config(sim::Scenario::kGrip, 10.0);
  sim::SimConfig fine = coarse;
  const int base = sim::Simulator(coarse).effectiveSubsteps();
  fine.substeps = 2 * base;
  ASSERT_EQ(sim::Simulator(fine).effectiveSubsteps(), 2 * base);
  const auto a = sim::simulate(coarse);
  const auto b = sim::simulate(fine);
  double worst = 0.0, f_max = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    for (std::size_t j = 0; j < 2; ++j) {
      worst = std::max(worst, std::abs(a[i].true_force_n[j] - b[i].true_force_n[j]));
      f_max = std::max(f_max, a[i].true_force_n[j]);
    }
  }
  ASSERT_GT(f_max, 0.5) << "the comparison must include grasps";
  EXPECT_LT(worst, 1e-3) << base << " vs " << 2 * base << " RK4 steps per ms";
  std::printf("convergence: %d vs %d RK4 steps per 1 ms cycle: max |dF| = %.3g N over 10 s (max F %.2f N)\n",
              base, 2 * base, worst, f_max);
}

TEST(Simulator, rejectsOutOfRangeConfiguration) {
  sim::SimConfig c;
  c.duration_s = 0.0;
  EXPECT_NE(sim::validateSimConfig(c).find("duration_s"), std::string::npos);
  EXPECT_THROW(sim::Simulator{c}, std::invalid_argument);
  c = {};
  c.lubrication = 0.0;
  EXPECT_NE(sim::validateSimConfig(c).find("lubrication"), std::string::npos);
  c = {};
  c.friction_scale = -1.0;
  EXPECT_NE(sim::validateSimConfig(c).find("friction_scale"), std::string::npos);
  c = {};
  c.substeps = 0;
  EXPECT_NE(sim::validateSimConfig(c).find("substeps"), std::string::npos);
  c = {};
  c.free_start_s = c.duration_s + 1.0;
  EXPECT_NE(sim::validateSimConfig(c).find("free_start_s"), std::string::npos);
  c = {};
  c.measurement.torque_offset_nm = 0.2;
  EXPECT_NE(sim::validateSimConfig(c).find("torque_offset_nm"), std::string::npos);
  EXPECT_TRUE(sim::validateSimConfig(sim::SimConfig{}).empty());
}
