// SPDX-License-Identifier: MIT
#include "tools/sim/simulator.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

#include <fmt/format.h>

namespace gripforce::cli::sim {

namespace {

constexpr double kPi = std::numbers::pi;
/// Largest squeeze the planner asks of the nominal tube [N]. Cable stretch, friction and the slow integral
/// action leave the true force at 40-70 % of it, so recorded grasps peak between about 0.2 and 3.7 N.
constexpr double kSqueezeMaxN = 4.6;
/// |λ| h bound for the RK4 sub-step (stability limit 2.78 on the negative real axis).
constexpr double kMaxRateTimesStep = 2.0;

/// xoshiro256** (Blackman & Vigna 2018), seeded through splitmix64: fixed output on every platform.
class Rng {
 public:
  Rng(std::uint64_t seed, std::uint64_t stream) {
    std::uint64_t z = seed ^ (0x9E3779B97F4A7C15ull * (stream + 1));
    for (auto& word : s_) {
      z += 0x9E3779B97F4A7C15ull;
      std::uint64_t v = z;
      v = (v ^ (v >> 30)) * 0xBF58476D1CE4E5B9ull;
      v = (v ^ (v >> 27)) * 0x94D049BB133111EBull;
      word = v ^ (v >> 31);
    }
  }
  std::uint64_t next() {
    const std::uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }
  /// Uniform in [0, 1) with 53 random bits.
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /// Standard normal (Box–Muller, both values used).
  double normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = 1.0 - uniform();  // (0, 1]: log never sees 0
    const double u2 = uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare_ = r * std::sin(2.0 * kPi * u2);
    has_spare_ = true;
    return r * std::cos(2.0 * kPi * u2);
  }

 private:
  static std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  std::array<std::uint64_t, 4> s_{};
  bool has_spare_ = false;
  double spare_ = 0.0;
};

// Independent streams: changing a physics parameter never changes the motion plan or the noise draws.
enum Stream : std::uint64_t { kStreamJaws = 1, kStreamWrist, kStreamRoll, kStreamTorque, kStreamForce };

/// Moves N coordinates together from `from` to `to` on a minimum-jerk profile, then holds.
template <std::size_t N>
struct Move {
  std::array<double, N> from{};
  std::array<double, N> to{};
  double start_s = 0.0;
  double duration_s = 0.0;
  double hold_until_s = 0.0;

  void eval(double t, std::array<double, N>& pos, std::array<double, N>& vel) const {
    const double s = duration_s > 0.0 ? std::clamp((t - start_s) / duration_s, 0.0, 1.0) : 1.0;
    // Minimum-jerk profile 10s³ − 15s⁴ + 6s⁵: zero speed and acceleration at both ends, so a new move
    // never kicks the drives; its peak speed is 15/8 Δ/T at s = 1/2.
    const double shape = s * s * s * (10.0 + s * (-15.0 + 6.0 * s));
    const double rate = duration_s > 0.0 ? 30.0 * s * s * (1.0 - s) * (1.0 - s) / duration_s : 0.0;
    for (std::size_t i = 0; i < N; ++i) {
      pos[i] = from[i] + (to[i] - from[i]) * shape;
      vel[i] = (to[i] - from[i]) * rate;
    }
  }
  /// Start a move at t whose fastest coordinate peaks at `peak_speed`.
  void start(double t, const std::array<double, N>& target, double peak_speed, double hold_s) {
    from = to;
    to = target;
    double largest = 0.0;
    for (std::size_t i = 0; i < N; ++i) largest = std::max(largest, std::abs(to[i] - from[i]));
    start_s = t;
    duration_s = std::max(0.3, 1.875 * largest / peak_speed);  // short moves slower: the drives track them
    hold_until_s = t + duration_s + hold_s;
  }
};

}  // namespace

std::string validateSimConfig(const SimConfig& c) {
  auto bad = [](const char* what, double v, const char* range) {
    return fmt::format("{} = {} is out of range (allowed: {})", what, v, range);
  };
  if (!(c.duration_s > 0.0 && c.duration_s <= 1e6)) return bad("duration_s", c.duration_s, "0 < s <= 1e6");
  if (c.substeps < 1 || c.substeps > 10000) return bad("substeps", c.substeps, "1..10000");
  if (!(c.friction_scale >= 0.0 && c.friction_scale <= 10.0))
    return bad("friction_scale", c.friction_scale, "0..10");
  if (!(c.tube_stiffness_scale > 0.0 && c.tube_stiffness_scale <= 100.0))
    return bad("tube_stiffness_scale", c.tube_stiffness_scale, "0 < x <= 100");
  if (!(c.lubrication >= 0.1 && c.lubrication <= 10.0)) return bad("lubrication", c.lubrication, "0.1..10");
  const MeasurementParams& m = c.measurement;
  if (!(m.encoder_counts_per_rev >= 1.0))
    return bad("encoder_counts_per_rev", m.encoder_counts_per_rev, ">= 1");
  if (!(m.torque_noise_sd_nm >= 0.0)) return bad("torque_noise_sd_nm", m.torque_noise_sd_nm, ">= 0");
  if (!(std::abs(m.torque_offset_nm) <= 0.1))
    return bad("torque_offset_nm", m.torque_offset_nm, "|x| <= 0.1");
  if (!(c.free_start_s >= 0.0 && c.free_start_s <= c.duration_s))
    return bad("free_start_s", c.free_start_s, "0 <= x <= duration_s");
  if (!(m.force_noise_sd_n >= 0.0)) return bad("force_noise_sd_n", m.force_noise_sd_n, ">= 0");
  if (!(m.force_spike_probability >= 0.0 && m.force_spike_probability <= 1.0))
    return bad("force_spike_probability", m.force_spike_probability, "0..1");
  if (!(c.controller.torque_limit_nm > 0.0))
    return bad("torque_limit_nm", c.controller.torque_limit_nm, "> 0");
  return {};
}

struct Simulator::Impl {
  explicit Impl(const SimConfig& cfg) : config(cfg), params(effectiveParams(cfg)), model(params) {}

  static GripperParams effectiveParams(const SimConfig& cfg) {
    GripperParams p = cfg.gripper;
    p.scaleFriction(cfg.friction_scale);
    p.applyLubrication(cfg.lubrication);
    p.tube.stiffness_n_m_pow *= cfg.tube_stiffness_scale;
    p.tube.present = cfg.scenario == Scenario::kGrip && cfg.gripper.tube.present;
    return p;
  }

  SimConfig config;
  GripperParams params;
  GripperModel model;
  int substeps = static_cast<int>(
      std::max<double>(config.substeps, std::ceil(model.stiffestRate_1_s() * kCycleS / kMaxRateTimesStep)));
  Rng rng_jaws{config.seed, kStreamJaws};
  Rng rng_wrist{config.seed, kStreamWrist};
  Rng rng_roll{config.seed, kStreamRoll};
  Rng rng_torque{config.seed, kStreamTorque};
  Rng rng_force{config.seed, kStreamForce};

  State x{};
  Torques tau{};  ///< applied over the current cycle
  std::uint64_t cycle = 0;

  Move<2> jaws;  ///< θ_L, θ_R references
  Move<1> wrist;
  Move<1> roll;
  bool jaws_closing_next = true;  ///< the next jaw move closes (squeeze / near-close)
  bool engage_high_next = true;   ///< free start: the next sweep goes to the wider pose

  struct Pid {
    double kp = 0, kd = 0, ki = 0;  ///< [N·m/rad], [N·m·s/rad], [N·m/(rad·s)]
    double friction_ff_nm = 0.0;    ///< Coulomb friction feed-forward at the capstan [N·m]
    double integral_nm = 0.0;
    double prev_pos_rad = 0.0;
    double vel_rad_s = 0.0;  ///< filtered encoder rate
  };
  std::array<Pid, kJoints> pid{};
  double vel_alpha = 0.0;
  double encoder_step_rad = 0.0;

  void init() {
    const MotionLimits& lim = config.limits;
    const double open = std::min(0.9, lim.jaw_max_rad * lim.margin);
    jaws.to = {open, open};
    jaws.hold_until_s = 0.2;
    wrist.hold_until_s = 0.1;
    roll.hold_until_s = 0.3;
    x = model.restState({0.0, 0.0, open, open});
    encoder_step_rad = 2.0 * kPi / config.measurement.encoder_counts_per_rev;
    const ControllerParams& cp = config.controller;
    const double w = 2.0 * kPi * cp.bandwidth_hz;
    for (std::size_t j = 0; j < kJoints; ++j) {
      const JointParams& jp = params.joint[j];
      const double ratio = jp.link_radius_m / jp.motor_radius_m;
      // Inertia seen at the capstan through a rigid cable: A_m + J_l (r_l/r_m)².
      const double inertia = jp.motor_inertia_kg_m2 + jp.link_inertia_kg_m2 * ratio * ratio;
      pid[j].kp = inertia * w * w;
      pid[j].kd = 2.0 * cp.damping_ratio * w * inertia;
      pid[j].ki = pid[j].kp * cp.integral_ratio * w;
      const JointParams& nominal = config.gripper.joint[j];
      // Link-side torque reaches the capstan divided by r_l/r_m (equal power through the cable).
      pid[j].friction_ff_nm =
          cp.friction_feedforward *
          (nominal.motor_coulomb_nm +
           (nominal.link_coulomb_nm + nominal.pulley_coulomb_n * nominal.link_radius_m) / ratio);
      pid[j].prev_pos_rad = quantise(motorPos(x, j));
    }
    vel_alpha = 1.0 - std::exp(-2.0 * kPi * cp.velocity_filter_hz * kCycleS);
  }

  [[nodiscard]] double quantise(double q) const {
    return std::round(q / encoder_step_rad) * encoder_step_rad;
  }

  /// Opening seen by the tube, d_L sin θ_L + d_R sin θ_R [m].
  [[nodiscard]] double gap(double th_l, double th_r) const {
    const TubeParams& t = config.gripper.tube;
    return t.contact_left_m * std::sin(th_l) + t.contact_right_m * std::sin(th_r);
  }

  /// Half-opening h (θ_L = h + y, θ_R = h − y) that squeezes the nominal tube to force F.
  [[nodiscard]] double squeezeHalfOpening(double yaw, double force_n) const {
    const TubeParams& t = config.gripper.tube;  // nominal: the planner does not know the scale factors
    const double delta = std::pow(force_n / t.stiffness_n_m_pow, 1.0 / t.exponent);
    const double target = t.diameter_m - delta;
    double lo = 0.0, hi = 1.2;  // gap() increases in h on [0, 1.2] for |y| ≤ 0.3
    for (int i = 0; i < 60; ++i) {
      const double mid = 0.5 * (lo + hi);
      (gap(mid + yaw, mid - yaw) < target ? lo : hi) = mid;
    }
    return 0.5 * (lo + hi);
  }

  void planJaws(double t) {
    const MotionLimits& lim = config.limits;
    const double jmin = lim.jaw_min_rad * lim.margin, jmax = lim.jaw_max_rad * lim.margin;
    const double speed = rng_jaws.uniform(0.5, 1.0) * lim.jaw_speed_rad_s * lim.speed_margin;
    std::array<double, 2> target{};
    double hold = 0.0;
    const bool grip = params.tube.present;
    const double d_sum = config.gripper.tube.contact_left_m + config.gripper.tube.contact_right_m;
    if (grip && t < config.free_start_s) {
      // Engagement routine, the same in every session and seed (a calibration compares two sessions'
      // windows): both jaws sweep between two open poses clear of the tube (gap ≥ 1.2 D at 0.8 rad) at 80 %
      // of the speed limit; the grasps follow it.
      const double h = engage_high_next ? std::min(1.2, jmax) : 0.8;
      engage_high_next = !engage_high_next;
      jaws.start(t, {h, h}, 0.8 * lim.jaw_speed_rad_s * lim.speed_margin, 0.1);
      jaws_closing_next = true;
      return;
    }
    if (grip) {
      const double yaw = jaws_closing_next ? 0.5 * (jaws.to[0] - jaws.to[1]) : rng_jaws.uniform(-0.3, 0.3);
      if (jaws_closing_next) {
        const double force_n = rng_jaws.uniform(0.3, kSqueezeMaxN);
        const double h = squeezeHalfOpening(yaw, force_n);
        // Command past the contact angle by the nominal cable stretch of that load, γ/(2 k_e) / r_l with
        // γ = F d cos θ / r_l, as a grasp controller that knows its cable would.
        const TubeParams& tube = config.gripper.tube;
        const std::array<double, 2> arm = {tube.contact_left_m * std::cos(h + yaw),
                                           tube.contact_right_m * std::cos(h - yaw)};
        for (std::size_t s = 0; s < 2; ++s) {
          const double r_l = config.gripper.joint[kJawLeft + s].link_radius_m;
          const double stretch_m = force_n * arm[s] / r_l / (2.0 * config.gripper.cable_stiffness_n_m);
          target[s] = (s == 0 ? h + yaw : h - yaw) - stretch_m / r_l;
        }
        hold = rng_jaws.uniform(0.3, 1.2);
      } else {
        // Mostly a short release just clear of the tube (gap ≥ 1.2 D), one in four a wide open to the limit.
        const double wide = jmax - std::abs(yaw);
        const double h =
            rng_jaws.uniform() < 0.25 ? rng_jaws.uniform(0.9, wide) : rng_jaws.uniform(0.72, 0.9);
        target = {h + yaw, h - yaw};
        hold = rng_jaws.uniform(0.1, 0.5);
      }
    } else {
      // Free motion: open and near-close anywhere in the seed range; the jaws never touch each other
      // (opening ≥ 1.5 mm) and there is nothing between them.
      for (int tries = 0; tries < 1000; ++tries) {
        target = {rng_jaws.uniform(jmin, jmax), rng_jaws.uniform(jmin, jmax)};
        const double opening = gap(target[0], target[1]) / (0.5 * d_sum);  // ≈ sin θ_L + sin θ_R
        if (std::abs(target[0] - target[1]) > 2.0) continue;
        if (jaws_closing_next ? (opening >= 0.15 && opening <= 0.6) : opening >= 0.9) break;
      }
      hold = rng_jaws.uniform(0.1, 0.8);
    }
    jaws.start(t, target, speed, hold);
    jaws_closing_next = !jaws_closing_next;
  }

  static void planAxis(Move<1>& move, Rng& rng, double t, double limit, double speed, double margin,
                       double speed_margin) {
    move.start(t, {rng.uniform(-limit * margin, limit * margin)},
               rng.uniform(0.3, 1.0) * speed * speed_margin, rng.uniform(0.0, 0.6));
  }

  void references(double t, std::array<double, kJoints>& ref, std::array<double, kJoints>& ref_rate) {
    const MotionLimits& lim = config.limits;
    if (t >= jaws.hold_until_s) planJaws(t);
    // The engagement routine moves the jaws alone (wrist and roll hold their start poses).
    const bool engaging = t < config.free_start_s;
    if (config.wrist_motion && !engaging && t >= wrist.hold_until_s)
      planAxis(wrist, rng_wrist, t, lim.wrist_limit_rad, lim.wrist_speed_rad_s, lim.margin, lim.speed_margin);
    if (!engaging && t >= roll.hold_until_s)
      planAxis(roll, rng_roll, t, lim.roll_limit_rad, lim.roll_speed_rad_s, lim.margin, lim.speed_margin);
    std::array<double, 2> jp{}, jv{};
    std::array<double, 1> p1{}, v1{};
    jaws.eval(t, jp, jv);
    ref[kJawLeft] = jp[0];
    ref[kJawRight] = jp[1];
    ref_rate[kJawLeft] = jv[0];
    ref_rate[kJawRight] = jv[1];
    wrist.eval(t, p1, v1);
    ref[kWrist] = p1[0];
    ref_rate[kWrist] = v1[0];
    roll.eval(t, p1, v1);
    ref[kRoll] = p1[0];
    ref_rate[kRoll] = v1[0];
  }

  void step(SimSample& out) {
    const double t = static_cast<double>(cycle) * kCycleS;
    const MeasurementParams& m = config.measurement;
    const Outputs o = model.outputs(x);
    out.cycle = cycle;
    out.time_s = t;
    out.sequence = static_cast<std::uint8_t>(cycle & 0xFFu);
    for (std::size_t j = 0; j < kJoints; ++j) {
      out.motor_position_rad[j] = motorPos(x, j);
      out.link_position_rad[j] = linkPos(x, j);
      out.link_velocity_rad_s[j] = linkVel(x, j);
      out.applied_torque_nm[j] = tau[j];
      out.measured_position_rad[j] = quantise(motorPos(x, j));
      out.measured_torque_nm[j] = tau[j] + m.torque_offset_nm + m.torque_noise_sd_nm * rng_torque.normal();
    }
    out.contact_force_n = o.contact_force_n;
    for (std::size_t s = 0; s < 2; ++s) {
      out.true_force_n[s] = o.sensor_force_n[s];
      double noise = m.force_noise_sd_n * rng_force.normal();
      if (rng_force.uniform() < m.force_spike_probability) {
        const double spike = rng_force.uniform(m.force_spike_min_n, m.force_spike_max_n);
        noise += rng_force.uniform() < 0.5 ? -spike : spike;
      }
      out.measured_force_n[s] = o.sensor_force_n[s] + noise;
    }

    // Controller: capstan references from link references through the cable kinematics (with coupling).
    std::array<double, kJoints> ref{}, ref_rate{};
    references(t, ref, ref_rate);
    out.reference_rad = ref;
    const double limit = config.controller.torque_limit_nm;
    for (std::size_t j = 0; j < kJoints; ++j) {
      const JointParams& jp = params.joint[j];
      const double ratio = jp.link_radius_m / jp.motor_radius_m;
      // Decoupling as on a real robot: the jaw capstans follow the wrist angle measured by its encoder
      // (rigid-cable kinematics), not the wrist reference, so a lagging wrist does not drag the jaws.
      const JointParams& wp = params.joint[kWrist];
      const double wrist_ratio = wp.motor_radius_m / wp.link_radius_m;
      const double wrist_meas = wrist_ratio * out.measured_position_rad[kWrist];
      const double q_ref = model.motorForLink(j, ref[j], wrist_meas);
      const double v_ref = ratio * ref_rate[j] + jp.wrist_coupling * wrist_ratio * pid[kWrist].vel_rad_s;
      Pid& c = pid[j];
      const double q = out.measured_position_rad[j];
      c.vel_rad_s += vel_alpha * ((q - c.prev_pos_rad) / kCycleS - c.vel_rad_s);
      c.prev_pos_rad = q;
      const double e = q_ref - q;
      // Friction feed-forward from the reference rate, with the controller's nominal (unscaled) friction.
      const double ff = c.friction_ff_nm * v_ref / std::sqrt(v_ref * v_ref + 0.1 * 0.1);
      const double u = c.kp * e + c.kd * (v_ref - c.vel_rad_s) + c.integral_nm + ff;
      const double u_sat = std::clamp(u, -limit, limit);
      // Conditional integration (anti-windup): stop integrating into the saturation.
      if (u == u_sat || (u > 0.0) != (e > 0.0)) c.integral_nm += c.ki * e * kCycleS;
      tau[j] = u_sat;
    }

    const double h = kCycleS / substeps;
    for (int i = 0; i < substeps; ++i) model.rk4Step(x, tau, h);
    ++cycle;
  }
};

Simulator::Simulator(const SimConfig& config) {
  const std::string error = validateSimConfig(config);
  if (!error.empty()) throw std::invalid_argument(error);
  impl_ = std::make_unique<Impl>(config);
  impl_->init();
  total_cycles_ = static_cast<std::uint64_t>(std::llround(config.duration_s * kCycleHz));
}

Simulator::~Simulator() = default;

const GripperParams& Simulator::gripper() const { return impl_->params; }

int Simulator::effectiveSubsteps() const { return impl_->substeps; }

bool Simulator::next(SimSample& out) {
  if (impl_->cycle >= total_cycles_) return false;
  impl_->step(out);
  return true;
}

std::vector<SimSample> simulate(const SimConfig& config) {
  Simulator sim(config);
  std::vector<SimSample> samples(sim.totalCycles());
  for (SimSample& s : samples) sim.next(s);
  return samples;
}

}  // namespace gripforce::cli::sim
