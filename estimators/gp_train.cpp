// SPDX-License-Identifier: MIT
#include "estimators/gp_train.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <mutex>
#include <nlopt.hpp>
#include <numbers>
#include <random>
#include <stdexcept>
#include <thread>

#include "estimators/gp_kernel.hpp"
#include "estimators/gp_predictor.hpp"
#include "estimators/gp_train_lml.hpp"

namespace gripforce::est {
namespace {

/// The whole symmetric E of train_detail::seCorrelationLower.
Eigen::MatrixXd seExp(const Eigen::MatrixXd& xs, const GpHyper& h) {
  const Eigen::Index n = xs.rows();
  Eigen::MatrixXd e(n, n);
  train_detail::seCorrelationLower(xs.data(), n, xs.cols(), h, e.data());
  for (Eigen::Index j = 0; j + 1 < n; ++j) e.row(j).tail(n - j - 1) = e.col(j).tail(n - j - 1).transpose();
  return e;
}

/// One start of the optimisation: its own state, so starts run on separate threads.
struct Objective {
  const Eigen::MatrixXd* xs = nullptr;
  const Eigen::VectorXd* ys = nullptr;
  int start = 0;
  int evaluations = 0;
  double best_lml = -std::numeric_limits<double>::infinity();  ///< of this start
  std::vector<double> best_theta;
  /// Shared by all starts: the best LML so far (progress display only) and the callback, under `mutex`.
  std::mutex* mutex = nullptr;
  double* best_all = nullptr;
  const GpProgressFn* progress = nullptr;
  train_detail::LmlWorkspacePtr workspace = train_detail::makeLmlWorkspace();
};

double nloptObjective(const std::vector<double>& theta, std::vector<double>& grad, void* data) {
  auto* o = static_cast<Objective*>(data);
  ++o->evaluations;
  const Eigen::VectorXd t =
      Eigen::Map<const Eigen::VectorXd>(theta.data(), static_cast<Eigen::Index>(theta.size()));
  const double lml = train_detail::logMarginalLikelihood(o->xs->data(), o->xs->rows(), o->xs->cols(),
                                                         o->ys->data(), fromLogParams(t),
                                                         grad.empty() ? nullptr : grad.data(), *o->workspace);
  if (!std::isfinite(lml)) {
    std::fill(grad.begin(), grad.end(), 0.0);
    return -1e100;  // K not positive definite here: the line search backs off
  }
  if (lml > o->best_lml) {
    o->best_lml = lml;
    o->best_theta = theta;
  }
  if (*o->progress) {
    const std::lock_guard<std::mutex> lock(*o->mutex);
    *o->best_all = std::max(*o->best_all, lml);
    if (o->evaluations % 10 == 0)
      (*o->progress)(GpTrainProgress{o->start, o->evaluations, lml, *o->best_all});
  }
  return lml;
}

}  // namespace

GpHyper paperHyper(std::size_t dims) {
  GpHyper h;
  h.length_scale.fill(0.0);
  for (std::size_t k = 0; k < dims && k < kGpMaxDims; ++k) h.length_scale[k] = 1.2;
  h.signal_sd = 0.3;
  h.noise_sd = 0.6;
  return h;
}

void standardise(const std::vector<double>& inputs, const std::vector<double>& targets, std::size_t dims,
                 const GpStandardisation& norm, Eigen::MatrixXd& xs, Eigen::VectorXd& ys) {
  const std::size_t n = targets.size();
  xs.resize(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(dims));
  ys.resize(static_cast<Eigen::Index>(n));
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t k = 0; k < dims; ++k)
      xs(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(k)) =
          standardisedInput(inputs[i * dims + k], norm, k);
    ys(static_cast<Eigen::Index>(i)) = standardisedTarget(targets[i], norm);
  }
}

Eigen::MatrixXd kernelMatrix(const Eigen::MatrixXd& xs, const GpHyper& h) {
  Eigen::MatrixXd k = seExp(xs, h) * (h.signal_sd * h.signal_sd);  // σ_f² · seCorrelation = seKernel
  k.diagonal().array() += h.noise_sd * h.noise_sd;
  return k;
}

Eigen::VectorXd toLogParams(const GpHyper& h, std::size_t dims) {
  Eigen::VectorXd t(static_cast<Eigen::Index>(dims + 2));
  for (std::size_t k = 0; k < dims; ++k) t(static_cast<Eigen::Index>(k)) = std::log(h.length_scale[k]);
  t(static_cast<Eigen::Index>(dims)) = std::log(h.signal_sd);
  t(static_cast<Eigen::Index>(dims + 1)) = std::log(h.noise_sd);
  return t;
}

GpHyper fromLogParams(const Eigen::VectorXd& t) {
  GpHyper h;
  h.length_scale.fill(0.0);
  const Eigen::Index d = t.size() - 2;
  for (Eigen::Index k = 0; k < d; ++k) h.length_scale[static_cast<std::size_t>(k)] = std::exp(t(k));
  h.signal_sd = std::exp(t(d));
  h.noise_sd = std::exp(t(d + 1));
  return h;
}

double logMarginalLikelihood(const Eigen::MatrixXd& xs, const Eigen::VectorXd& ys, const GpHyper& h,
                             Eigen::VectorXd* grad) {
  const train_detail::LmlWorkspacePtr ws = train_detail::makeLmlWorkspace();
  if (grad == nullptr)
    return train_detail::logMarginalLikelihood(xs.data(), xs.rows(), xs.cols(), ys.data(), h, nullptr, *ws);
  grad->setZero(xs.cols() + 2);
  return train_detail::logMarginalLikelihood(xs.data(), xs.rows(), xs.cols(), ys.data(), h, grad->data(),
                                             *ws);
}

GpHyper optimiseHyper(const Eigen::MatrixXd& xs, const Eigen::VectorXd& ys, const GpTrainConfig& config,
                      double& best_lml, const GpProgressFn& progress) {
  const std::size_t d = static_cast<std::size_t>(xs.cols());
  const std::size_t p = d + 2;
  std::vector<double> lo(p), hi(p);
  for (std::size_t k = 0; k < d; ++k) {
    lo[k] = std::log(config.bounds.length_min);
    hi[k] = std::log(config.bounds.length_max);
  }
  lo[d] = std::log(config.bounds.signal_min);
  hi[d] = std::log(config.bounds.signal_max);
  lo[d + 1] = std::log(config.bounds.noise_min);
  hi[d + 1] = std::log(config.bounds.noise_max);

  // Every start point is drawn here, in start order from one generator, before any runs: start i's point and
  // its L-BFGS run depend on i alone, so the result does not depend on the number of threads.
  const int starts = config.restarts + 1;  // the initial point, then config.restarts random ones
  std::vector<std::vector<double>> initial(static_cast<std::size_t>(starts), std::vector<double>(p));
  std::mt19937_64 rng(config.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const Eigen::VectorXd t0 = toLogParams(config.initial, d);
  for (std::size_t k = 0; k < p; ++k)
    initial[0][k] = std::clamp(t0(static_cast<Eigen::Index>(k)), lo[k], hi[k]);
  for (std::size_t s = 1; s < initial.size(); ++s)
    for (std::size_t k = 0; k < p; ++k) initial[s][k] = lo[k] + (hi[k] - lo[k]) * unit(rng);

  std::mutex mutex;
  double best_all = -std::numeric_limits<double>::infinity();
  std::vector<Objective> runs(initial.size());
  for (Objective& r : runs) {
    r.xs = &xs;
    r.ys = &ys;
    r.mutex = &mutex;
    r.best_all = &best_all;
    r.progress = &progress;
  }
  std::vector<std::exception_ptr> failures(initial.size());
  auto runStart = [&](std::size_t s) {
    Objective& obj = runs[s];
    obj.start = static_cast<int>(s);
    try {
      nlopt::opt opt(nlopt::LD_LBFGS, static_cast<unsigned>(p));
      opt.set_lower_bounds(lo);
      opt.set_upper_bounds(hi);
      opt.set_max_objective(nloptObjective, &obj);
      opt.set_maxeval(config.max_evaluations);
      opt.set_ftol_rel(1e-13);
      opt.set_xtol_rel(1e-10);
      std::vector<double> theta = initial[s];
      double value = 0.0;
      try {
        (void)opt.optimize(theta, value);
      } catch (const std::runtime_error&) {
        // NLopt's roundoff-limited or failed line search: the best point evaluated so far stands.
      } catch (const std::invalid_argument&) {
      }
    } catch (...) {
      failures[s] = std::current_exception();  // e.g. std::bad_alloc: rethrown below, by start order
    }
  };
  const unsigned hardware = std::max(1U, std::thread::hardware_concurrency());
  const std::size_t threads =
      std::min<std::size_t>(initial.size(), config.threads > 0 ? static_cast<std::size_t>(config.threads)
                                                               : static_cast<std::size_t>(hardware));
  std::atomic<std::size_t> next{0};
  auto worker = [&] {
    for (std::size_t s = next++; s < initial.size(); s = next++) runStart(s);
  };
  std::vector<std::thread> pool;
  for (std::size_t t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (std::thread& t : pool) t.join();
  for (const std::exception_ptr& f : failures)
    if (f) std::rethrow_exception(f);

  // The best start by LML; a tie goes to the lower start index.
  std::vector<double> overall_theta;
  double overall = -std::numeric_limits<double>::infinity();
  for (const Objective& r : runs) {
    if (!r.best_theta.empty() && r.best_lml > overall) {
      overall = r.best_lml;
      overall_theta = r.best_theta;
    }
  }
  if (overall_theta.empty()) throw std::runtime_error("GP hyperparameter optimisation found no valid point");
  best_lml = overall;
  return fromLogParams(Eigen::Map<const Eigen::VectorXd>(overall_theta.data(), static_cast<Eigen::Index>(p)));
}

GpCvScore blockedCv(const Eigen::MatrixXd& xs, const Eigen::VectorXd& ys, const GpHyper& hyper,
                    std::size_t folds) {
  return blockedCv(xs, ys, hyper, folds, nullptr);
}

GpCvScore blockedCv(const Eigen::MatrixXd& xs, const Eigen::VectorXd& ys, const GpHyper& hyper,
                    std::size_t folds, std::vector<GpCvPoint>* points) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const auto n = static_cast<std::size_t>(xs.rows());
  folds = std::clamp<std::size_t>(folds, 2, std::max<std::size_t>(n / 2, 2));
  if (points != nullptr) points->clear();
  if (n < 4) return {kInf, kInf};
  const double sf2 = hyper.signal_sd * hyper.signal_sd;
  const double sn2 = hyper.noise_sd * hyper.noise_sd;
  // The kernel of all pairs once; every fold takes its training and cross blocks from it.
  const Eigen::MatrixXd e = seExp(xs, hyper);
  std::vector<Eigen::Index> train, held;
  double total = 0.0, squared = 0.0;
  for (std::size_t f = 0; f < folds; ++f) {
    const std::size_t lo = n * f / folds, hi = n * (f + 1) / folds;
    train.clear();
    held.clear();
    for (std::size_t i = 0; i < n; ++i)
      (i >= lo && i < hi ? held : train).push_back(static_cast<Eigen::Index>(i));
    Eigen::MatrixXd k = sf2 * e(train, train);
    k.diagonal().array() += sn2;
    const Eigen::LLT<Eigen::MatrixXd> llt(k);
    if (llt.info() != Eigen::Success) return {kInf, kInf};
    const Eigen::VectorXd alpha = llt.solve(ys(train));
    const Eigen::MatrixXd ks = sf2 * e(train, held);  // k(X_train, x_held) columns
    const auto m = static_cast<Eigen::Index>(held.size());
    const Eigen::VectorXd mean = ks.transpose() * alpha;
    const Eigen::MatrixXd v = llt.matrixL().solve(ks);
    for (Eigen::Index c = 0; c < m; ++c) {
      const double latent = std::max(sf2 - v.col(c).squaredNorm(), 0.0);
      const double var = latent + sn2;
      const double err = ys(held[static_cast<std::size_t>(c)]) - mean(c);
      if (points != nullptr) points->push_back({err, latent});
      total += 0.5 * std::log(2.0 * std::numbers::pi * var) + 0.5 * err * err / var;
      squared += err * err;
    }
  }
  return {total / static_cast<double>(n), std::sqrt(squared / static_cast<double>(n))};
}

double blockedCvScore(const Eigen::MatrixXd& xs, const Eigen::VectorXd& ys, const GpHyper& hyper,
                      std::size_t folds) {
  return blockedCv(xs, ys, hyper, folds).nlpd;
}

double blockedCvRmseN(const GpJawModel& jaw, std::size_t folds) {
  Eigen::MatrixXd xs;
  Eigen::VectorXd ys;
  standardise(jaw.inputs, jaw.targets, jaw.dims, jaw.norm, xs, ys);
  return blockedCv(xs, ys, jaw.hyper, folds).rmse * jaw.norm.output_scale_n;
}

double nearestRankQuantile(std::vector<double>& v, double q) {
  std::sort(v.begin(), v.end());
  const double rank = std::ceil(q * static_cast<double>(v.size()));
  const auto i = static_cast<std::size_t>(std::clamp(rank, 1.0, static_cast<double>(v.size())));
  return v[i - 1];
}

GpCalibration calibrateJaw(GpJawModel& jaw, const GpTrainConfig& config) {
  GpCalibration cal;
  const double sy = jaw.norm.output_scale_n;
  const double sn2 = jaw.hyper.noise_sd * jaw.hyper.noise_sd;
  const double sf = jaw.hyper.signal_sd;
  // The sensor cannot be noisier than the GP's whole noise term: what σ_n leaves over is model error.
  const double ss = std::min(std::max(config.sensor_noise_sd_n, 0.0) / sy, jaw.hyper.noise_sd);
  const double ss2 = ss * ss;
  const double sm2 = std::max(0.0, sn2 - ss2);
  jaw.sensor_noise_sd_n = ss * sy;
  jaw.sigma_scale = 1.0;
  jaw.ood_latent_sd_n = config.ood_cv_quantile >= 1.0 ? sf * sy : 0.999 * sf * sy;
  Eigen::MatrixXd xs;
  Eigen::VectorXd ys;
  standardise(jaw.inputs, jaw.targets, jaw.dims, jaw.norm, xs, ys);
  std::vector<GpCvPoint> pts;
  if (!std::isfinite(blockedCv(xs, ys, jaw.hyper, config.cv_folds, &pts).nlpd) || pts.empty()) {
    cal.ood_latent_sd_n = jaw.ood_latent_sd_n;
    return cal;  // too few points or no factor: the GP's own σ, the range box alone
  }
  cal.points = pts.size();
  auto coverage = [&](double kappa) {
    std::size_t in = 0;
    for (const GpCvPoint& p : pts)
      if (p.error * p.error <= 9.0 * (kappa * kappa * (p.latent_var + sm2) + ss2)) ++in;
    return static_cast<double>(in) / static_cast<double>(pts.size());
  };
  cal.coverage_before = coverage(1.0);
  if (config.calibrate_sigma) {
    std::vector<double> k2;
    k2.reserve(pts.size());
    for (const GpCvPoint& p : pts) {
      const double need = std::max(0.0, p.error * p.error / 9.0 - ss2);
      const double a = p.latent_var + sm2;
      k2.push_back(need == 0.0 ? 0.0 : (a > 0.0 ? need / a : std::numeric_limits<double>::infinity()));
    }
    // 1e-9 above the quantile point's own κ, so rounding in κ² cannot leave that point just outside.
    const double kappa =
        std::sqrt(nearestRankQuantile(k2, std::clamp(config.sigma_coverage, 0.0, 1.0))) * (1.0 + 1e-9);
    jaw.sigma_scale = std::clamp(kappa, kMinSigmaScale, kMaxSigmaScale);
  }
  cal.sigma_scale = jaw.sigma_scale;
  cal.coverage_after = coverage(jaw.sigma_scale);
  if (config.ood_cv_quantile < 1.0) {
    std::vector<double> latent_sd;
    latent_sd.reserve(pts.size());
    for (const GpCvPoint& p : pts) latent_sd.push_back(std::sqrt(p.latent_var));
    const double q = nearestRankQuantile(latent_sd, std::max(config.ood_cv_quantile, 0.0));
    jaw.ood_latent_sd_n = std::min(q, 0.999 * sf) * sy;
  }
  cal.ood_latent_sd_n = jaw.ood_latent_sd_n;
  return cal;
}

GpHyper selectHyperByBlockedCv(const Eigen::MatrixXd& xs, const Eigen::VectorXd& ys,
                               const GpTrainConfig& config, double& best_score,
                               const GpProgressFn& progress) {
  const std::size_t d = static_cast<std::size_t>(xs.cols());
  const GpHyperBounds& b = config.bounds;
  GpHyper best = config.initial;
  for (std::size_t k = 0; k < d; ++k)
    best.length_scale[k] = std::clamp(best.length_scale[k], b.length_min, b.length_max);
  best.signal_sd = std::clamp(best.signal_sd, b.signal_min, b.signal_max);
  best.noise_sd = std::clamp(best.noise_sd, b.noise_min, b.noise_max);
  best_score = blockedCvScore(xs, ys, best, config.cv_folds);
  GpTrainProgress report;
  int evaluations = 1;
  for (int sweep = 0; sweep < 4; ++sweep) {
    bool improved = false;
    for (std::size_t p = 0; p < d + 2; ++p) {
      GpHyper sweep_best = best;
      for (double factor : {0.25, 0.5, 2.0, 4.0}) {
        GpHyper h = best;
        double& v = p < d ? h.length_scale[p] : (p == d ? h.signal_sd : h.noise_sd);
        const double lo = p < d ? b.length_min : (p == d ? b.signal_min : b.noise_min);
        const double hi = p < d ? b.length_max : (p == d ? b.signal_max : b.noise_max);
        v = std::clamp(v * factor, lo, hi);
        const double score = blockedCvScore(xs, ys, h, config.cv_folds);
        ++evaluations;
        if (score < best_score - 1e-9) {
          best_score = score;
          sweep_best = h;
          improved = true;
        }
      }
      best = sweep_best;
      if (progress) {
        report.start = sweep;
        report.evaluations = evaluations;
        report.lml = -best_score;
        report.best_lml = -best_score;
        progress(report);
      }
    }
    if (!improved) break;
  }
  if (!std::isfinite(best_score)) throw std::runtime_error("GP cross-validation found no valid point");
  return best;
}

std::vector<std::size_t> selectSubset(const std::vector<double>& inputs, std::size_t dims,
                                      const GpStandardisation& norm, std::size_t max_points) {
  const std::size_t n = dims == 0 ? 0 : inputs.size() / dims;
  std::vector<std::size_t> chosen;
  if (n <= max_points) {
    for (std::size_t i = 0; i < n; ++i) chosen.push_back(i);
    return chosen;
  }
  std::vector<double> min_d2(n, std::numeric_limits<double>::infinity());
  std::size_t next = 0;
  while (chosen.size() < max_points) {
    chosen.push_back(next);
    const double* c = &inputs[next * dims];
    std::size_t arg = 0;
    double best = -1.0;
    for (std::size_t i = 0; i < n; ++i) {
      double r2 = 0.0;
      for (std::size_t k = 0; k < dims; ++k) {
        const double dz = (inputs[i * dims + k] - c[k]) / norm.input_scale[k];
        r2 += dz * dz;
      }
      min_d2[i] = std::min(min_d2[i], r2);
      if (min_d2[i] > best) {
        best = min_d2[i];
        arg = i;
      }
    }
    next = arg;
  }
  std::sort(chosen.begin(), chosen.end());
  return chosen;
}

double fitCoupling(const std::vector<double>& q_jaw_rad, const std::vector<double>& q_wrist_rad) {
  const std::size_t n = std::min(q_jaw_rad.size(), q_wrist_rad.size());
  if (n < 2) return 0.0;
  double mj = 0.0, mw = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    mj += q_jaw_rad[i];
    mw += q_wrist_rad[i];
  }
  mj /= static_cast<double>(n);
  mw /= static_cast<double>(n);
  double sww = 0.0, swj = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    sww += (q_wrist_rad[i] - mw) * (q_wrist_rad[i] - mw);
    swj += (q_wrist_rad[i] - mw) * (q_jaw_rad[i] - mj);
  }
  // A wrist held still still twitches by encoder counts under the coupling's reaction; a slope fitted to that
  // is noise (c = −45 rad/rad was seen on a held wrist). Below kMinWristRmsRad of motion, c is not fitted.
  if (sww <= kMinWristRmsRad * kMinWristRmsRad * static_cast<double>(n)) return 0.0;
  return swj / sww;
}

GpJawModel trainJaw(const std::vector<double>& inputs, const std::vector<double>& targets, std::size_t dims,
                    const GpTrainConfig& config, const GpProgressFn& progress, GpCalibration* calibration) {
  const std::size_t n = targets.size();
  if (dims < 1 || dims > kGpMaxDims) throw std::invalid_argument("GP input dimension must be 1..4");
  if (n < 2) throw std::invalid_argument("GP training needs at least 2 points");
  if (n > kGpMaxPoints)
    throw std::invalid_argument("GP training set of " + std::to_string(n) +
                                " points exceeds the maximum of " + std::to_string(kGpMaxPoints) +
                                " (decimate or subset it)");
  if (inputs.size() != n * dims) throw std::invalid_argument("GP inputs are not N×D");
  for (double v : inputs)
    if (!std::isfinite(v)) throw std::invalid_argument("non-finite GP training input");
  for (double v : targets)
    if (!std::isfinite(v)) throw std::invalid_argument("non-finite GP training target");
  if (config.probes > kGpMaxProbes) throw std::invalid_argument("too many probes requested");

  GpJawModel m;
  m.dims = dims;
  m.inputs = inputs;
  m.targets = targets;
  m.norm = computeStandardisation(inputs, targets, dims);
  Eigen::MatrixXd xs;
  Eigen::VectorXd ys;
  standardise(inputs, targets, dims, m.norm, xs, ys);

  GpHyper initial = config.initial;
  for (std::size_t k = 0; k < dims; ++k)
    if (!(initial.length_scale[k] > 0.0)) initial.length_scale[k] = 1.2;
  for (std::size_t k = dims; k < kGpMaxDims; ++k) initial.length_scale[k] = 0.0;
  if (config.cross_validate || config.optimize) {
    GpTrainConfig c = config;
    c.initial = initial;
    double best = 0.0;  // CV score or LML; the model records the LML below either way
    m.hyper = config.cross_validate ? selectHyperByBlockedCv(xs, ys, c, best, progress)
                                    : optimiseHyper(xs, ys, c, best, progress);
  } else {
    m.hyper = initial;
  }

  // One factorisation gives the stored L, α and the recorded LML.
  Eigen::MatrixXd l = kernelMatrix(xs, m.hyper);
  const Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>> llt(l);
  if (llt.info() != Eigen::Success) throw std::runtime_error("GP kernel matrix is not positive definite");
  const Eigen::VectorXd alpha = llt.solve(ys);
  m.alpha.assign(alpha.data(), alpha.data() + n);
  m.chol.resize(n * (n + 1) / 2);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = 0; j <= i; ++j)
      m.chol[i * (i + 1) / 2 + j] = l(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j));
  m.log_marginal_likelihood = train_detail::lmlOfFactor(l.data(), l.rows(), ys.data(), alpha.data());

  for (std::size_t k = 0; k < dims; ++k) {
    m.range_min[k] = std::numeric_limits<double>::infinity();
    m.range_max[k] = -std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < n; ++i) {
      m.range_min[k] = std::min(m.range_min[k], inputs[i * dims + k]);
      m.range_max[k] = std::max(m.range_max[k], inputs[i * dims + k]);
    }
  }
  m.range_margin = config.range_margin;
  // κ, σ_s and the OOD threshold, before the probes, which record the σ.
  const GpCalibration cal = calibrateJaw(m, config);
  if (calibration != nullptr) *calibration = cal;

  // Training RMSE and probes with the run-time predictor itself, so the probes check the code that runs.
  GpJawPredictor predictor;
  std::string error;
  if (!predictor.load(m, GpVarianceMode::kExact, error))
    throw std::runtime_error("trained GP invalid: " + error);
  double se = 0.0;
  GpPrediction p;
  for (std::size_t i = 0; i < n; ++i) {
    GpVector x{};
    for (std::size_t k = 0; k < dims; ++k) x[k] = inputs[i * dims + k];
    predictor.predict(x, p);
    se += (p.mean_n - targets[i]) * (p.mean_n - targets[i]);
  }
  m.train_rmse_n = std::sqrt(se / static_cast<double>(n));
  // Probes: training points spread over the set, and the centre of the training box.
  for (std::size_t q = 0; q < config.probes; ++q) {
    GpProbe probe;
    if (q + 1 == config.probes) {
      for (std::size_t k = 0; k < dims; ++k) probe.input[k] = 0.5 * (m.range_min[k] + m.range_max[k]);
    } else {
      const std::size_t i = config.probes > 1 ? q * (n - 1) / (config.probes - 1) : 0;
      for (std::size_t k = 0; k < dims; ++k) probe.input[k] = inputs[i * dims + k];
    }
    predictor.predict(probe.input, p);
    probe.mean_n = p.mean_n;
    probe.sigma_n = p.sigma_n;
    m.probes.push_back(probe);
  }
  return m;
}

}  // namespace gripforce::est
