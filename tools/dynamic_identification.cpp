// SPDX-License-Identifier: MIT
#include "tools/dynamic_identification.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "drivers/protocol.hpp"
#include "estimators/gp_train.hpp"

namespace gripforce::cli {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
/// |tanh(x) − sign(x)| < 2 % for |x| > 2.3: a row "moves" when |q̇_m| > 2.3 v_c.
constexpr double kMovingSpeedInCoulombSpeeds = 2.3;
/// A series' interval may be off the median period by this fraction before the series is cut.
constexpr double kPeriodTolerance = 0.1;
}  // namespace

SavitzkyGolay savitzkyGolay(std::span<const double> y, std::size_t h, double period_s) {
  SavitzkyGolay out;
  const std::size_t n = y.size();
  out.value.assign(n, 0.0);
  out.first.assign(n, 0.0);
  out.second.assign(n, 0.0);
  if (h == 0 || n < 2 * h + 1) return out;
  // Least squares y_k ≈ a0 + a1 k + a2 k² over k = −h..h: the basis {1, k, k² − m} is orthogonal, m the mean
  // of k². Sums of k², k⁴ over −h..h in closed form.
  const double hd = static_cast<double>(h);
  const double count = 2.0 * hd + 1.0;
  const double sum_k2 = hd * (hd + 1.0) * count / 3.0;
  const double sum_k4 = hd * (hd + 1.0) * count * (3.0 * hd * hd + 3.0 * hd - 1.0) / 15.0;
  const double m = sum_k2 / count;
  const double sum_c2 = sum_k4 - count * m * m;  // Σ (k² − m)²
  for (std::size_t i = h; i + h < n; ++i) {
    double s0 = 0.0, s1 = 0.0, s2 = 0.0;
    for (std::size_t j = 0; j < 2 * h + 1; ++j) {
      const double k = static_cast<double>(j) - hd;
      const double v = y[i - h + j];
      s0 += v;
      s1 += k * v;
      s2 += k * k * v;
    }
    const double a2 = (s2 - m * s0) / sum_c2;
    out.value[i] = s0 / count - a2 * m;
    out.first[i] = s1 / sum_k2 / period_s;
    out.second[i] = 2.0 * a2 / (period_s * period_s);
  }
  return out;
}

namespace {

/// One regression row before the coupling is chosen: filtered signals at one sample.
struct RawRow {
  double qdd_m, qd_m, qdd_w, qd_w, tau, f;
};

/// A parametrisation: the physical unknowns θ = (A_m, F_cm, F_vm, F_cl, F_vl, g) as θ = S φ over the fitted
/// φ, with lower bounds on φ.
constexpr int kPhysical = 6;
struct Parametrisation {
  Eigen::MatrixXd s;          // kPhysical × k
  std::vector<double> lower;  // k
};

struct Solution {
  Eigen::VectorXd phi;
  Eigen::MatrixXd cov;  // of φ, unit residual variance (× σ² for the standard errors)
  std::vector<bool> fixed;
  double rss = kInf;
  double condition = kInf;
};

/// The six physical columns of one row for coupling c.
Eigen::Matrix<double, kPhysical, 1> physicalColumns(const RawRow& r, double c, double rho, double vc) {
  const double qd_c = r.qd_m - c * r.qd_w;
  Eigen::Matrix<double, kPhysical, 1> x;
  x << r.qdd_m - c * r.qdd_w, std::tanh(qd_c / vc), qd_c, rho * std::tanh(rho * qd_c / vc), rho * rho * qd_c,
      r.f;
  return x;
}
double targetOf(const RawRow& r, double c, double sign, double rho, double link_inertia) {
  return sign * r.tau - rho * rho * link_inertia * (r.qdd_m - c * r.qdd_w);
}

/// Bounded least squares (active set on the lower bounds) of the rows in the parametrisation.
Solution solve(const std::vector<RawRow>& rows, double c, double sign, double rho, double vc,
               double link_inertia, const Parametrisation& par) {
  const auto k = static_cast<Eigen::Index>(par.lower.size());
  Eigen::MatrixXd ata = Eigen::MatrixXd::Zero(k, k);
  Eigen::VectorXd atb = Eigen::VectorXd::Zero(k);
  double btb = 0.0;
  for (const RawRow& r : rows) {
    const Eigen::VectorXd a = par.s.transpose() * physicalColumns(r, c, rho, vc);
    const double b = targetOf(r, c, sign, rho, link_inertia);
    ata.selfadjointView<Eigen::Lower>().rankUpdate(a);
    atb += a * b;
    btb += b * b;
  }
  ata = ata.selfadjointView<Eigen::Lower>();
  Solution sol;
  const Eigen::VectorXd d = ata.diagonal().cwiseSqrt();
  if (!(d.minCoeff() > 0.0)) return sol;  // a column 0 in every row: condition ∞
  const Eigen::VectorXd di = d.cwiseInverse();
  const Eigen::MatrixXd corr = di.asDiagonal() * ata * di.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(corr);
  const double lo = eig.eigenvalues().minCoeff(), hi = eig.eigenvalues().maxCoeff();
  sol.condition = lo > 0.0 ? std::sqrt(hi / lo) : kInf;
  sol.phi = Eigen::VectorXd::Zero(k);
  sol.cov = Eigen::MatrixXd::Zero(k, k);
  sol.fixed.assign(static_cast<std::size_t>(k), false);
  if (!std::isfinite(sol.condition)) return sol;
  for (Eigen::Index pass = 0; pass <= k; ++pass) {
    std::vector<Eigen::Index> free;
    for (Eigen::Index i = 0; i < k; ++i)
      if (!sol.fixed[static_cast<std::size_t>(i)]) free.push_back(i);
    const auto nf = static_cast<Eigen::Index>(free.size());
    Eigen::MatrixXd m(nf, nf);
    Eigen::VectorXd rhs(nf);
    for (Eigen::Index a = 0; a < nf; ++a) {
      rhs(a) = atb(free[a]);
      for (Eigen::Index i = 0; i < k; ++i)
        if (sol.fixed[static_cast<std::size_t>(i)]) rhs(a) -= ata(free[a], i) * sol.phi(i);
      for (Eigen::Index b = 0; b < nf; ++b) m(a, b) = ata(free[a], free[b]) * di(free[a]) * di(free[b]);
      rhs(a) *= di(free[a]);
    }
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(m);
    const Eigen::VectorXd x = ldlt.solve(rhs);
    const Eigen::MatrixXd inv = ldlt.solve(Eigen::MatrixXd::Identity(nf, nf));
    Eigen::Index worst = -1;
    double worst_excess = 0.0;
    for (Eigen::Index a = 0; a < nf; ++a) {
      const Eigen::Index i = free[a];
      sol.phi(i) = x(a) * di(i);
      const double excess = (par.lower[static_cast<std::size_t>(i)] - sol.phi(i)) * d(i);
      if (excess > worst_excess) {
        worst_excess = excess;
        worst = i;
      }
    }
    sol.cov.setZero();
    for (Eigen::Index a = 0; a < nf; ++a)
      for (Eigen::Index b = 0; b < nf; ++b) sol.cov(free[a], free[b]) = inv(a, b) * di(free[a]) * di(free[b]);
    if (worst < 0) break;
    sol.fixed[static_cast<std::size_t>(worst)] = true;
    sol.phi(worst) = par.lower[static_cast<std::size_t>(worst)];
  }
  // rss = bᵀb − 2 φᵀAᵀb + φᵀAᵀAφ: exact enough for a search criterion; the final residual is recomputed.
  sol.rss = std::max(0.0, btb - 2.0 * sol.phi.dot(atb) + sol.phi.dot(ata * sol.phi));
  return sol;
}

}  // namespace

LinearFitResult fitJawModel(std::span<const JawSeries> series, const est::JawModelParams& nominal,
                            const IdentifyOptions& options) {
  if (const std::string why = est::validateJawModelParams(nominal); !why.empty())
    throw std::runtime_error("nominal parameters: " + why);
  const double rho = nominal.motor_radius_m / nominal.link_radius_m;
  const double vc = nominal.coulomb_speed_rad_s;
  const double link_inertia = nominal.link_inertia_kg_m2;

  std::vector<RawRow> rows;
  std::size_t moving = 0;
  double force_ss = 0.0, wrist_s = 0.0, wrist_ss = 0.0;
  const std::size_t h = options.half_window;
  for (const JawSeries& s : series) {
    const std::size_t n = s.motor_rad.size();
    if (s.torque_nm.size() != n || s.force_n.size() != n || (!s.wrist_rad.empty() && s.wrist_rad.size() != n))
      throw std::invalid_argument("jaw series of unequal lengths");
    if (n < 2 * h + 1) continue;
    const std::vector<double> zeros(s.wrist_rad.empty() ? n : 0, 0.0);
    const std::span<const double> wrist = s.wrist_rad.empty() ? std::span<const double>(zeros) : s.wrist_rad;
    const SavitzkyGolay q = savitzkyGolay(s.motor_rad, h, s.period_s);
    const SavitzkyGolay w = savitzkyGolay(wrist, h, s.period_s);
    const SavitzkyGolay tau = savitzkyGolay(s.torque_nm, h, s.period_s);
    const SavitzkyGolay f = savitzkyGolay(s.force_n, h, s.period_s);
    for (std::size_t i = h; i + h < n; ++i) {
      rows.push_back({q.second[i], q.first[i], w.second[i], w.first[i], tau.value[i], f.value[i]});
      force_ss += f.value[i] * f.value[i];
      wrist_s += wrist[i];
      wrist_ss += wrist[i] * wrist[i];
      if (std::abs(q.first[i]) > kMovingSpeedInCoulombSpeeds * vc) ++moving;
    }
  }
  const std::size_t n = rows.size();
  if (n < options.min_rows)
    throw std::runtime_error(std::to_string(n) +
                             " regression rows (cycles with a force frame and the jaw's "
                             "drive enabled, " +
                             std::to_string(2 * h + 1) +
                             " or more in a row); identification needs at least " +
                             std::to_string(options.min_rows));
  if (static_cast<double>(moving) < options.min_moving_fraction * static_cast<double>(n)) {
    char buf[300];
    std::snprintf(buf, sizeof buf,
                  "too few moving cycles: %zu of %zu rows have the motor moving (|dq_m/dt| > %.3g rad/s); at "
                  "least %.0f %% are needed to separate friction from inertia and the grip force: record the "
                  "jaw opening and closing",
                  moving, n, kMovingSpeedInCoulombSpeeds * vc, 100.0 * options.min_moving_fraction);
    throw std::runtime_error(buf);
  }
  if (!(std::sqrt(force_ss / static_cast<double>(n)) > 1e-3))
    throw std::runtime_error(
        "the measured grip force is 0 throughout (RMS below 1 mN): identification needs "
        "recordings with a force sensor while the jaw grips");
  const double nd = static_cast<double>(n);
  const double wrist_rms = std::sqrt(std::max(0.0, wrist_ss / nd - (wrist_s / nd) * (wrist_s / nd)));

  // φ = (A_m, Coulomb factor, viscous factor, g): each friction factor scales the given motor:jaw split
  // (both parts 0: all on the motor side).
  double cm0 = nominal.motor_coulomb_nm, cl0 = nominal.link_coulomb_nm;
  if (cm0 + cl0 <= 0.0) cm0 = 1.0;
  double vm0 = nominal.motor_viscous_nm_s, vl0 = nominal.link_viscous_nm_s;
  if (vm0 + vl0 <= 0.0) vm0 = 1.0;
  Parametrisation combined{Eigen::MatrixXd::Zero(kPhysical, 4),
                           {options.min_inertia_fraction * nominal.motor_inertia_kg_m2, 0.0, 0.0, -kInf}};
  combined.s(0, 0) = 1.0;
  combined.s(1, 1) = cm0;
  combined.s(3, 1) = cl0;
  combined.s(2, 2) = vm0;
  combined.s(4, 2) = vl0;
  combined.s(5, 3) = 1.0;

  LinearFitResult result;
  result.rows = n;
  result.moving_rows = moving;
  const bool search = options.fit_coupling && wrist_rms >= est::kMinWristRmsRad;
  // The coupling c for one torque sign: searched (grid over [−2, 2] rad/rad, the coupling of a jaw cable
  // over the wrist idlers being below 1, then golden section in the best cell) or as given; its SE from the
  // curvature of the residual sum of squares, rss(c) ≈ rss* + ½ rss'' δ², var(c) = 2 σ² / rss'' (× the
  // window inflation).
  const auto fit_coupling = [&](double sign, double& c, double& c_se) {
    c = search || !options.fit_coupling ? options.coupling : 0.0;
    c_se = 0.0;
    const auto rss_at = [&](double cc) { return solve(rows, cc, sign, rho, vc, link_inertia, combined).rss; };
    if (!search) return rss_at(c);
    constexpr double kRange = 2.0, kStep = 0.05;
    double best = kInf;
    for (double cc = -kRange; cc <= kRange + 1e-12; cc += kStep) {
      const double r = rss_at(cc);
      if (r < best) best = r, c = cc;
    }
    double a = c - kStep, b = c + kStep;
    const double g = 0.5 * (std::sqrt(5.0) - 1.0);
    double x1 = b - g * (b - a), x2 = a + g * (b - a), f1 = rss_at(x1), f2 = rss_at(x2);
    for (int it = 0; it < 40 && b - a > 1e-5; ++it) {
      if (f1 < f2) {
        b = x2, x2 = x1, f2 = f1, x1 = b - g * (b - a), f1 = rss_at(x1);
      } else {
        a = x1, x1 = x2, f1 = f2, x2 = a + g * (b - a), f2 = rss_at(x2);
      }
    }
    c = 0.5 * (a + b);
    const double dc = 1e-3;
    const double r0 = rss_at(c), curv = (rss_at(c + dc) - 2.0 * r0 + rss_at(c - dc)) / (dc * dc);
    if (curv > 0.0) c_se = std::sqrt(2.0 * (r0 / nd) * static_cast<double>(2 * h + 1) / curv);
    return r0;
  };
  // The torque sign: friction opposes motion, so with the wrong sign the bounded fit (friction ≥ 0) cannot
  // explain the torque; the sign with the smaller residual is the drive's convention.
  double c = 0.0, c_se = 0.0, sign = 1.0;
  {
    double c_neg = 0.0, se_neg = 0.0;
    const double rss_pos =
        options.fit_torque_sign || options.torque_sign > 0.0 ? fit_coupling(1.0, c, c_se) : kInf;
    const double rss_neg =
        options.fit_torque_sign || options.torque_sign < 0.0 ? fit_coupling(-1.0, c_neg, se_neg) : kInf;
    if (rss_neg < rss_pos) c = c_neg, c_se = se_neg, sign = -1.0;
  }
  result.torque_sign = sign;
  result.coupling = c;
  const Solution sol = solve(rows, c, sign, rho, vc, link_inertia, combined);
  const Parametrisation* par = &combined;
  result.condition = sol.condition;
  if (!(sol.condition <= options.max_condition)) {
    char buf[220];
    std::snprintf(buf, sizeof buf,
                  "singular regressor (condition number %.3g > %.3g): the recordings do not excite inertia, "
                  "friction and grip force independently (vary speed and grip)",
                  sol.condition, options.max_condition);
    throw std::runtime_error(buf);
  }
  const Eigen::Matrix<double, kPhysical, 1> theta = par->s * sol.phi;
  double rss = 0.0, tss = 0.0;
  for (const RawRow& r : rows) {
    const double b = targetOf(r, c, sign, rho, link_inertia);
    const double e = b - physicalColumns(r, c, rho, vc).dot(theta);
    rss += e * e;
    tss += r.tau * r.tau;
  }
  result.residual_rms_nm = std::sqrt(rss / nd);
  result.torque_rms_nm = std::sqrt(tss / nd);
  std::size_t free_count = 0;
  for (const bool f : sol.fixed) free_count += f ? 0 : 1;
  // σ² (AᵀA)⁻¹ × the window length: the smoothed residuals are correlated over one window, so n rows carry
  // about n / (2h + 1) independent ones.
  const double sigma2 = rss / static_cast<double>(n > free_count ? n - free_count : 1);
  const Eigen::MatrixXd cov_theta =
      par->s * sol.cov * par->s.transpose() * sigma2 * static_cast<double>(2 * h + 1);

  const double g = theta(5);
  const double g_se = std::sqrt(cov_theta(5, 5));
  if (!(std::abs(g) > 3.0 * g_se))
    throw std::runtime_error(
        "the grip force does not show in the motor torque (torque per newton within 3 "
        "standard errors of 0): no grasp in the recordings, or the wrong jaw's sensor");
  est::JawModelParams p = nominal;
  p.motor_inertia_kg_m2 = theta(0);
  p.motor_coulomb_nm = theta(1);
  p.motor_viscous_nm_s = theta(2);
  p.link_coulomb_nm = theta(3);
  p.link_viscous_nm_s = theta(4);
  p.force_direction = g < 0.0 ? 1.0 : -1.0;  // Γ = … − ρ s L f: g = −ρ s L
  p.contact_lever_m = std::abs(g) / rho;
  result.params = p;
  // Which physical parameters sit on a bound: those whose fitted φ was fixed and maps onto them.
  std::array<bool, kPhysical> bound{};
  for (Eigen::Index i = 0; i < sol.phi.size(); ++i)
    if (sol.fixed[static_cast<std::size_t>(i)])
      for (int k = 0; k < kPhysical; ++k) bound[static_cast<std::size_t>(k)] |= par->s(k, i) != 0.0;
  const std::array<double, kPhysical> lower = {
      options.min_inertia_fraction * nominal.motor_inertia_kg_m2, 0.0, 0.0, 0.0, 0.0, 1e-4};
  const auto add = [&](const char* name, const char* unit, double value, double se, double lo, bool at) {
    result.quantities.push_back({name, unit, value, se, lo, kInf, at});
  };
  const auto se = [&](int k) { return std::sqrt(std::max(0.0, cov_theta(k, k))); };
  add("motor_inertia_kg_m2", "kg m^2", theta(0), se(0), lower[0], bound[0]);
  add("motor_coulomb_nm", "N m", theta(1), se(1), 0.0, bound[1]);
  add("motor_viscous_nm_s", "N m s/rad", theta(2), se(2), 0.0, bound[2]);
  add("link_coulomb_nm", "N m", theta(3), se(3), 0.0, bound[3]);
  add("link_viscous_nm_s", "N m s/rad", theta(4), se(4), 0.0, bound[4]);
  add("contact_lever_m", "m", p.contact_lever_m, g_se / rho, lower[5], false);
  if (search) add("wrist_motor_coupling", "rad/rad", c, c_se, -2.0, false);
  result.coupling_fitted = search;
  return result;
}

std::vector<JawSeries> jawSeries(const Recording& rec, const est::InstrumentMap& instrument,
                                 std::size_t jaw) {
  std::vector<JawSeries> out;
  const double period_s = rec.medianCyclePeriod_s();
  if (!(period_s > 0.0)) return out;
  JawSeries cur;
  cur.period_s = period_s;
  std::int64_t last_us = -1;
  const auto flush = [&] {
    if (!cur.motor_rad.empty()) out.push_back(std::move(cur));
    cur = JawSeries{};
    cur.period_s = period_s;
  };
  for (const RecordedCycle& c : rec.cycles) {
    const bool ok = c.usable() && c.has_force && drv::jawInputsReady(c.status, instrument, jaw);
    if (!ok) {
      flush();
      last_us = -1;
      continue;
    }
    if (last_us >= 0 &&
        std::abs(static_cast<double>(c.time_us - last_us) * 1e-6 - period_s) > kPeriodTolerance * period_s)
      flush();
    last_us = c.time_us;
    cur.motor_rad.push_back(c.position_rad[instrument.jaw_motor[jaw] % est::kMotors]);
    cur.wrist_rad.push_back(c.position_rad[instrument.wrist_motor % est::kMotors]);
    cur.torque_nm.push_back(c.torque_nm[instrument.jaw_motor[jaw] % est::kMotors]);
    cur.force_n.push_back(c.measured_force_n[jaw]);
  }
  flush();
  return out;
}

UkfScore scoreDynamicUkf(const est::DynamicUkfConfig& config, const est::InstrumentMap& instrument,
                         std::span<const Recording> recordings, std::span<const bool> jaws) {
  est::DynamicUkf ukf(config, instrument);
  UkfScore score;
  double sum_abs = 0.0;
  std::size_t covered = 0;
  for (const Recording& rec : recordings) {
    ukf.reset();
    std::int64_t last_us = -1;
    for (const RecordedCycle& c : rec.cycles) {
      if (!c.usable()) continue;
      const double dt_s =
          last_us < 0 ? config.max_dt_s * 2.0 : static_cast<double>(c.time_us - last_us) * 1e-6;
      last_us = c.time_us;
      est::CycleOutput out{};
      ukf.step(c.input(dt_s), out);
      if (!c.has_force) continue;
      for (std::size_t j = 0; j < est::kJaws && j < jaws.size(); ++j) {
        if (!jaws[j] || (out[j].flags & est::est_flags::kValid) == 0 || !(out[j].sigma_n >= 0.0)) continue;
        if (!drv::jawInputsReady(c.status, instrument, j)) continue;
        const double e = std::abs(out[j].force_n - c.measured_force_n[j]);
        sum_abs += e;
        covered += e <= 3.0 * out[j].sigma_n ? 1 : 0;
        ++score.cycles;
      }
    }
  }
  if (score.cycles > 0) {
    score.mean_abs_n = sum_abs / static_cast<double>(score.cycles);
    score.coverage = static_cast<double>(covered) / static_cast<double>(score.cycles);
  }
  return score;
}

}  // namespace gripforce::cli
