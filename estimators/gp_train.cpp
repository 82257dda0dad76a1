// SPDX-License-Identifier: MIT
#include "estimators/gp_train.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <nlopt.hpp>
#include <numbers>
#include <random>
#include <stdexcept>

#include "estimators/gp_kernel.hpp"
#include "estimators/gp_predictor.hpp"

namespace gripforce::est {
namespace {

constexpr double kLog2Pi = 1.8378770664093453;  // log(2π)

/// ℓ_d⁻² of each input (gp_kernel.hpp's training order of r²).
GpVector inverseSquaredLengths(const GpHyper& h, std::size_t dims) {
  GpVector inv_l2{};
  for (std::size_t k = 0; k < dims; ++k) inv_l2[k] = inverseSquaredLength(h.length_scale[k]);
  return inv_l2;
}

/// Pairwise SE kernel without σ_f² (seCorrelation) of the rows of xs: E_ik = exp(−½ Σ_d (x_id − x_kd)²/ℓ_d²).
Eigen::MatrixXd seExp(const Eigen::MatrixXd& xs, const GpHyper& h) {
  const Eigen::Index n = xs.rows();
  const auto d = static_cast<std::size_t>(xs.cols());
  Eigen::MatrixXd e(n, n);
  const GpVector inv_l2 = inverseSquaredLengths(h, d);
  const auto stride = static_cast<std::size_t>(n);  // column-major: a row's entries are n apart
  for (Eigen::Index i = 0; i < n; ++i) {
    e(i, i) = seCorrelation(0.0);
    for (Eigen::Index j = 0; j < i; ++j)
      e(i, j) = e(j, i) =
          seCorrelation(seStandardisedSquaredDistance(&xs(i, 0), &xs(j, 0), d, stride, inv_l2.data()));
  }
  return e;
}

struct Objective {
  const Eigen::MatrixXd* xs;
  const Eigen::VectorXd* ys;
  int evaluations = 0;
  int start = 0;
  double best_lml = -std::numeric_limits<double>::infinity();
  std::vector<double> best_theta;
  double best_all = -std::numeric_limits<double>::infinity();
  const GpProgressFn* progress;
};

double nloptObjective(const std::vector<double>& theta, std::vector<double>& grad, void* data) {
  auto* o = static_cast<Objective*>(data);
  ++o->evaluations;
  Eigen::VectorXd t =
      Eigen::Map<const Eigen::VectorXd>(theta.data(), static_cast<Eigen::Index>(theta.size()));
  Eigen::VectorXd g;
  const double lml = logMarginalLikelihood(*o->xs, *o->ys, fromLogParams(t), grad.empty() ? nullptr : &g);
  if (!std::isfinite(lml)) {
    std::fill(grad.begin(), grad.end(), 0.0);
    return -1e100;  // K not positive definite here: the line search backs off
  }
  for (std::size_t i = 0; i < grad.size(); ++i) grad[i] = g(static_cast<Eigen::Index>(i));
  if (lml > o->best_lml) {
    o->best_lml = lml;
    o->best_theta = theta;
  }
  o->best_all = std::max(o->best_all, lml);
  if (*o->progress && o->evaluations % 10 == 0)
    (*o->progress)(GpTrainProgress{o->start, o->evaluations, lml, o->best_all});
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
  const Eigen::Index n = xs.rows();
  const Eigen::Index d = xs.cols();
  const double sf2 = h.signal_sd * h.signal_sd;
  const double sn2 = h.noise_sd * h.noise_sd;
  const Eigen::MatrixXd e = seExp(xs, h);
  Eigen::MatrixXd k = e * sf2;
  k.diagonal().array() += sn2;
  const Eigen::LLT<Eigen::MatrixXd> llt(k);
  if (llt.info() != Eigen::Success) return -std::numeric_limits<double>::infinity();
  const Eigen::VectorXd alpha = llt.solve(ys);  // Alg. 2.1 line 3
  const double log_det_half = llt.matrixLLT().diagonal().array().log().sum();
  const double lml = -0.5 * ys.dot(alpha) - log_det_half - 0.5 * static_cast<double>(n) * kLog2Pi;
  if (!std::isfinite(lml)) return -std::numeric_limits<double>::infinity();
  if (grad != nullptr) {
    // W = ααᵀ − K⁻¹; ∂lml/∂θ_j = ½ Σ_ik W_ik ∂K_ik/∂θ_j (W and ∂K symmetric: sum the lower triangle twice).
    //   ∂K/∂log σ_f = 2 σ_f² E,  ∂K/∂log σ_n = 2 σ_n² I,  ∂K/∂log ℓ_d = σ_f² E ∘ (Δ_d² / ℓ_d²).
    // K⁻¹ = L⁻ᵀL⁻¹ with L⁻¹ by block columns (each solves only the rows below its diagonal block: n³/3
    // flops instead of the n³ of a full triangular solve), then a symmetric rank update into the lower
    // triangle, the only part read below: 4/3 n³ in all, against 2 n³ for llt.solve(I).
    const Eigen::MatrixXd& lf = llt.matrixLLT();
    Eigen::MatrixXd linv = Eigen::MatrixXd::Zero(n, n);
    constexpr Eigen::Index kBlock = 64;
    for (Eigen::Index j0 = 0; j0 < n; j0 += kBlock) {
      const Eigen::Index b = std::min(kBlock, n - j0);
      const Eigen::Index nb = n - j0;
      linv.block(j0, j0, nb, b) =
          lf.block(j0, j0, nb, nb).triangularView<Eigen::Lower>().solve(Eigen::MatrixXd::Identity(nb, b));
    }
    Eigen::MatrixXd w = alpha * alpha.transpose();
    w.selfadjointView<Eigen::Lower>().rankUpdate(linv.transpose(), -1.0);
    grad->setZero(d + 2);
    const GpVector inv_l2 = inverseSquaredLengths(h, static_cast<std::size_t>(d));
    GpVector gl{};
    double gsf = 0.0;
    double trace = 0.0;
    for (Eigen::Index j = 0; j < n; ++j) {
      trace += w(j, j);
      gsf += 0.5 * w(j, j);  // E_jj = 1, counted once; off-diagonal pairs twice below
      for (Eigen::Index i = j + 1; i < n; ++i) {
        const double we = w(i, j) * e(i, j);
        gsf += we;
        for (Eigen::Index c = 0; c < d; ++c) {
          const double dx = xs(i, c) - xs(j, c);
          gl[static_cast<std::size_t>(c)] += we * dx * dx * inv_l2[static_cast<std::size_t>(c)];
        }
      }
    }
    // Off-diagonal sums above are over i > j, i.e. half of Σ_ik; the ½ of Eq. 5.9 cancels that factor 2.
    for (Eigen::Index c = 0; c < d; ++c) (*grad)(c) = sf2 * gl[static_cast<std::size_t>(c)];
    (*grad)(d) =
        2.0 * sf2 * gsf;  // ½·Σ_ik W_ik·2σ_f² E_ik = σ_f² (Σ_diag + 2 Σ_{i>j}) = 2σ_f² (½Σ_diag + Σ_{i>j})
    (*grad)(d + 1) = sn2 * trace;
  }
  return lml;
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

  Objective obj{&xs,
                &ys,
                0,
                0,
                -std::numeric_limits<double>::infinity(),
                {},
                -std::numeric_limits<double>::infinity(),
                &progress};
  std::vector<double> overall_theta;
  double overall = -std::numeric_limits<double>::infinity();
  std::mt19937_64 rng(config.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int start = 0; start <= config.restarts; ++start) {
    std::vector<double> theta(p);
    if (start == 0) {
      const Eigen::VectorXd t0 = toLogParams(config.initial, d);
      for (std::size_t k = 0; k < p; ++k)
        theta[k] = std::clamp(t0(static_cast<Eigen::Index>(k)), lo[k], hi[k]);
    } else {
      for (std::size_t k = 0; k < p; ++k) theta[k] = lo[k] + (hi[k] - lo[k]) * unit(rng);
    }
    nlopt::opt opt(nlopt::LD_LBFGS, static_cast<unsigned>(p));
    opt.set_lower_bounds(lo);
    opt.set_upper_bounds(hi);
    opt.set_max_objective(nloptObjective, &obj);
    opt.set_maxeval(config.max_evaluations);
    opt.set_ftol_rel(1e-13);
    opt.set_xtol_rel(1e-10);
    obj.evaluations = 0;
    obj.start = start;
    obj.best_lml = -std::numeric_limits<double>::infinity();
    obj.best_theta.clear();
    double value = 0.0;
    try {
      (void)opt.optimize(theta, value);
    } catch (const std::exception&) {
      // Round-off limited or failed line search: the best point evaluated so far stands.
    }
    if (!obj.best_theta.empty() && obj.best_lml > overall) {
      overall = obj.best_lml;
      overall_theta = obj.best_theta;
    }
  }
  if (overall_theta.empty()) throw std::runtime_error("GP hyperparameter optimisation found no valid point");
  best_lml = overall;
  return fromLogParams(Eigen::Map<const Eigen::VectorXd>(overall_theta.data(), static_cast<Eigen::Index>(p)));
}

double blockedCvScore(const Eigen::MatrixXd& xs, const Eigen::VectorXd& ys, const GpHyper& hyper,
                      std::size_t folds) {
  const auto n = static_cast<std::size_t>(xs.rows());
  folds = std::clamp<std::size_t>(folds, 2, std::max<std::size_t>(n / 2, 2));
  if (n < 4) return std::numeric_limits<double>::infinity();
  const double sf2 = hyper.signal_sd * hyper.signal_sd;
  const double sn2 = hyper.noise_sd * hyper.noise_sd;
  // The kernel of all pairs once; every fold takes its training and cross blocks from it.
  const Eigen::MatrixXd e = seExp(xs, hyper);
  std::vector<Eigen::Index> train, held;
  double total = 0.0;
  for (std::size_t f = 0; f < folds; ++f) {
    const std::size_t lo = n * f / folds, hi = n * (f + 1) / folds;
    train.clear();
    held.clear();
    for (std::size_t i = 0; i < n; ++i)
      (i >= lo && i < hi ? held : train).push_back(static_cast<Eigen::Index>(i));
    Eigen::MatrixXd k = sf2 * e(train, train);
    k.diagonal().array() += sn2;
    const Eigen::LLT<Eigen::MatrixXd> llt(k);
    if (llt.info() != Eigen::Success) return std::numeric_limits<double>::infinity();
    const Eigen::VectorXd alpha = llt.solve(ys(train));
    const Eigen::MatrixXd ks = sf2 * e(train, held);  // k(X_train, x_held) columns
    const auto m = static_cast<Eigen::Index>(held.size());
    const Eigen::VectorXd mean = ks.transpose() * alpha;
    const Eigen::MatrixXd v = llt.matrixL().solve(ks);
    for (Eigen::Index c = 0; c < m; ++c) {
      const double var = std::max(sf2 - v.col(c).squaredNorm(), 0.0) + sn2;
      const double err = ys(held[static_cast<std::size_t>(c)]) - mean(c);
      total += 0.5 * std::log(2.0 * std::numbers::pi * var) + 0.5 * err * err / var;
    }
  }
  return total / static_cast<double>(n);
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
                    const GpTrainConfig& config, const GpProgressFn& progress) {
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

  const Eigen::LLT<Eigen::MatrixXd> llt(kernelMatrix(xs, m.hyper));
  if (llt.info() != Eigen::Success) throw std::runtime_error("GP kernel matrix is not positive definite");
  const Eigen::VectorXd alpha = llt.solve(ys);
  const Eigen::MatrixXd l = llt.matrixL();
  m.alpha.assign(alpha.data(), alpha.data() + n);
  m.chol.resize(n * (n + 1) / 2);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = 0; j <= i; ++j)
      m.chol[i * (i + 1) / 2 + j] = l(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j));
  m.log_marginal_likelihood = logMarginalLikelihood(xs, ys, m.hyper);

  for (std::size_t k = 0; k < dims; ++k) {
    m.range_min[k] = std::numeric_limits<double>::infinity();
    m.range_max[k] = -std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < n; ++i) {
      m.range_min[k] = std::min(m.range_min[k], inputs[i * dims + k]);
      m.range_max[k] = std::max(m.range_max[k], inputs[i * dims + k]);
    }
  }
  m.range_margin = config.range_margin;
  m.ood_latent_sd_n = config.ood_latent_sd_fraction * m.hyper.signal_sd * m.norm.output_scale_n;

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
