// SPDX-License-Identifier: MIT
// `gripforce sim`: a simulated recording of the cable-driven gripper (docs/simulator.md).
#include <net/if.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>

#include "tools/cli.hpp"
#include "tools/sim/recording_writer.hpp"

namespace gripforce::cli {

namespace {

struct SimOptions {
  std::string scenario = "grip";
  double duration_s = 10.0;
  std::uint64_t seed = 1;
  std::string output;
  std::string interface_name = "vcan0";
  double start_time_s = static_cast<double>(sim::kDefaultStartTimeUs) * 1e-6;
  double friction_scale = 1.0;
  double tube_stiffness_scale = 1.0;
  double lubrication = 1.0;
  bool no_wrist = false;
  int substeps = sim::SimConfig{}.substeps;
  double torque_noise_sd_nm = sim::MeasurementParams{}.torque_noise_sd_nm;
  double force_noise_sd_n = sim::MeasurementParams{}.force_noise_sd_n;
  double torque_offset_nm = 0.0;
  double free_start_s = 0.0;
};

void runSim(const SimOptions& o) {
  sim::SimConfig config;
  config.scenario = o.scenario == "free" ? sim::Scenario::kFree : sim::Scenario::kGrip;
  config.duration_s = o.duration_s;
  config.seed = o.seed;
  config.friction_scale = o.friction_scale;
  config.tube_stiffness_scale = o.tube_stiffness_scale;
  config.lubrication = o.lubrication;
  config.wrist_motion = !o.no_wrist;
  config.substeps = o.substeps;
  config.measurement.torque_noise_sd_nm = o.torque_noise_sd_nm;
  config.measurement.force_noise_sd_n = o.force_noise_sd_n;
  config.measurement.torque_offset_nm = o.torque_offset_nm;
  config.free_start_s = o.free_start_s;
  const std::string invalid = sim::validateSimConfig(config);
  if (!invalid.empty()) {
    std::fprintf(stderr, "gripforce sim: %s\n", invalid.c_str());
    throw CLI::RuntimeError(kExitBadInput);
  }
  sim::RecordingOptions rec;
  rec.log_path = o.output;
  rec.interface_name = o.interface_name;
  rec.start_time_us = std::llround(o.start_time_s * 1e6);
  sim::RecordingStats stats;
  std::string error;
  const auto t0 = std::chrono::steady_clock::now();
  if (!sim::writeRecording(config, rec, stats, error)) {
    std::fprintf(stderr, "gripforce sim: %s\n", error.c_str());
    throw CLI::RuntimeError(kExitBadInput);
  }
  const double elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("gripforce sim: %s scenario, %.3f s, seed %llu: %llu cycles, %llu frames -> %s (truth: %s)\n",
              o.scenario.c_str(), o.duration_s, static_cast<unsigned long long>(o.seed),
              static_cast<unsigned long long>(stats.cycles), static_cast<unsigned long long>(stats.frames),
              o.output.c_str(), sim::truthPath(o.output).c_str());
  std::printf("  max true force left %.3f N, right %.3f N; %d RK4 steps per 1 ms cycle; took %.2f s\n",
              stats.max_true_force_n[0], stats.max_true_force_n[1], stats.substeps, elapsed_s);
}

}  // namespace

void addSimCommand(CLI::App& app) {
  auto opts = std::make_shared<SimOptions>();
  auto* cmd = app.add_subcommand(
      "sim",
      "Simulate the cable-driven 10 mm gripper on a 1 kHz position loop and write a candump -l log in the "
      "default "
      "protocol (motor frames 0x110..0x113 + sensor frame 0x300 every 1 ms) plus LOG.truth.csv with the "
      "noise-free truth (docs/simulator.md)");
  cmd->add_option("--scenario", opts->scenario,
                  "grip: repeated grasps of a 10 mm latex tube; free: no tube, true force 0")
      ->check(CLI::IsMember({"grip", "free"}))
      ->capture_default_str();
  cmd->add_option("--duration-s", opts->duration_s, "Recording length [s]")
      ->check(CLI::Range(0.001, 1e6))
      ->capture_default_str();
  cmd->add_option("--seed", opts->seed, "Random seed: same seed and options give identical bytes")
      ->capture_default_str();
  cmd->add_option("-o,--output", opts->output, "Output candump log (the truth CSV is written beside it)")
      ->required();
  cmd->add_option("--interface", opts->interface_name, "Interface name written on every log line")
      ->check([](const std::string& s) -> std::string {
        if (s.empty() || s.size() >= IFNAMSIZ) return "interface name must be 1..15 characters";
        if (s.find_first_of(" \t()#") != std::string::npos)
          return "interface name must not contain spaces, (, ) or #";
        return {};
      })
      ->capture_default_str();
  cmd->add_option("--start-time-s", opts->start_time_s,
                  "Timestamp of the first frame [s since the Unix epoch]")
      ->check(CLI::Range(0.0, 9.2e9))
      ->capture_default_str();
  cmd->add_option("--friction-scale", opts->friction_scale,
                  "Multiply every friction term (motor, jaw, cable-pulley; Coulomb and viscous)")
      ->check(CLI::Range(0.0, 10.0))
      ->capture_default_str();
  cmd->add_option("--tube-stiffness-scale", opts->tube_stiffness_scale,
                  "Multiply the latex tube stiffness (the grasp planner still assumes the nominal tube)")
      ->check(CLI::Range(0.01, 100.0))
      ->capture_default_str();
  cmd->add_option(
         "--lubrication", opts->lubrication,
         "Lubrication change inside the instrument: Coulomb friction / X, viscous friction * X (1 = dry "
         "nominal)")
      ->check(CLI::Range(0.1, 10.0))
      ->capture_default_str();
  cmd->add_flag("--no-wrist", opts->no_wrist,
                "Hold the wrist at 0 rad (no wrist-to-jaw cable coupling motion)");
  cmd->add_option(
         "--substeps", opts->substeps,
         "Minimum RK4 steps per 1 ms cycle (raised automatically when overrides stiffen the dynamics)")
      ->check(CLI::Range(1, 10000))
      ->capture_default_str();
  cmd->add_option("--torque-noise-nm", opts->torque_noise_sd_nm,
                  "Current-sensing torque noise, 1 sigma [N*m]")
      ->check(CLI::Range(0.0, 0.1))
      ->capture_default_str();
  cmd->add_option("--force-noise-n", opts->force_noise_sd_n, "Jaw force sensor noise, 1 sigma [N]")
      ->check(CLI::Range(0.0, 5.0))
      ->capture_default_str();
  cmd->add_option("--torque-offset-nm", opts->torque_offset_nm,
                  "Offset added to every reported drive torque: a session offset [N*m]")
      ->check(CLI::Range(-0.1, 0.1))
      ->capture_default_str();
  cmd->add_option("--free-start-s", opts->free_start_s,
                  "Grip scenario: the jaws first move open, clear of the tube, for this long (a free-motion "
                  "calibration window) [s]")
      ->check(CLI::Range(0.0, 1e6))
      ->capture_default_str();
  cmd->callback([opts] { runSim(*opts); });
}

}  // namespace gripforce::cli
