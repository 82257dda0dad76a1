// SPDX-License-Identifier: MIT
// The O(N³) part of GP training: K(X, X), its Cholesky factor, K⁻¹ and the LML gradient (gp_train_lml.hpp).
// This file alone may be compiled with -march (GRIPFORCE_TRAINING_MARCH, estimators/CMakeLists.txt): nothing
// allocated here is freed elsewhere or the other way round (inputs and outputs are caller-owned arrays; the
// workspace is created and destroyed here), so its Eigen heap layout may differ from the baseline files'.
#include "estimators/gp_train_lml.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>

#include "estimators/gp_kernel.hpp"

namespace gripforce::est::train_detail {
namespace {

constexpr double kLog2Pi = 1.8378770664093453;  // log(2π)

/// ℓ_d⁻² of each input (gp_kernel.hpp's training order of r²).
GpVector inverseSquaredLengths(const GpHyper& h, std::size_t dims) {
  GpVector inv_l2{};
  for (std::size_t k = 0; k < dims; ++k) inv_l2[k] = inverseSquaredLength(h.length_scale[k]);
  return inv_l2;
}

}  // namespace

struct LmlWorkspace {
  Eigen::MatrixXd e, k, linv, w;
  Eigen::VectorXd alpha;
  Eigen::ArrayXd we;
};

void LmlWorkspaceDeleter::operator()(LmlWorkspace* ws) const noexcept { delete ws; }

LmlWorkspacePtr makeLmlWorkspace() { return LmlWorkspacePtr(new LmlWorkspace); }

void seCorrelationLower(const double* xs_data, Eigen::Index n, Eigen::Index d, const GpHyper& h,
                        double* e_data) {
  const Eigen::Map<const Eigen::MatrixXd> xs(xs_data, n, d);
  Eigen::Map<Eigen::MatrixXd> e(e_data, n, n);
  const GpVector inv_l2 = inverseSquaredLengths(h, static_cast<std::size_t>(d));
  for (Eigen::Index j = 0; j < n; ++j) {
    const Eigen::Index m = n - j;
    auto r2 = e.col(j).tail(m).array();
    r2.setZero();
    for (Eigen::Index c = 0; c < d; ++c)
      r2 += (xs.col(c).tail(m).array() - xs(j, c)).square() * inv_l2[static_cast<std::size_t>(c)];
    seCorrelations(e.col(j).tail(m).data(), static_cast<std::size_t>(m));
  }
}

double lmlOfFactor(const double* l_data, Eigen::Index n, const double* ys_data, const double* alpha_data) {
  const Eigen::Map<const Eigen::MatrixXd> l(l_data, n, n);
  const Eigen::Map<const Eigen::VectorXd> ys(ys_data, n), alpha(alpha_data, n);
  const double log_det_half = l.diagonal().array().log().sum();
  const double lml = -0.5 * ys.dot(alpha) - log_det_half - 0.5 * static_cast<double>(n) * kLog2Pi;
  return std::isfinite(lml) ? lml : -std::numeric_limits<double>::infinity();
}

double logMarginalLikelihood(const double* xs_data, Eigen::Index n, Eigen::Index d, const double* ys_data,
                             const GpHyper& h, double* grad_data, LmlWorkspace& ws) {
  const Eigen::Map<const Eigen::MatrixXd> xs(xs_data, n, d);
  const Eigen::Map<const Eigen::VectorXd> ys(ys_data, n);
  const double sf2 = h.signal_sd * h.signal_sd;
  const double sn2 = h.noise_sd * h.noise_sd;
  // Only lower triangles are built and read: E, then K = σ_f² E + σ_n² I, factored in place (K's lower
  // triangle becomes L; one factorisation per evaluation).
  Eigen::MatrixXd& e = ws.e;
  e.resize(n, n);
  seCorrelationLower(xs_data, n, d, h, e.data());
  Eigen::MatrixXd& k = ws.k;
  k.resize(n, n);
  k.triangularView<Eigen::Lower>() = sf2 * e;
  k.diagonal().array() += sn2;
  const Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>> llt(k);
  if (llt.info() != Eigen::Success) return -std::numeric_limits<double>::infinity();
  Eigen::VectorXd& alpha = ws.alpha;
  alpha = llt.solve(ys);  // Alg. 2.1 line 3
  const double lml = lmlOfFactor(k.data(), n, ys_data, alpha.data());
  if (!std::isfinite(lml) || grad_data == nullptr) return lml;

  // W = ααᵀ − K⁻¹; ∂lml/∂θ_j = ½ Σ_ik W_ik ∂K_ik/∂θ_j (GPML Eq. 5.9; W and ∂K symmetric: the strict lower
  // triangle counts twice). No ∂K is formed: with E and Δ_d² at hand, each is an elementwise weight,
  //   ∂K/∂log σ_f = 2 σ_f² E,  ∂K/∂log σ_n = 2 σ_n² I,  ∂K/∂log ℓ_d = σ_f² E ∘ (Δ_d² / ℓ_d²).
  // K⁻¹ = L⁻ᵀL⁻¹ (LAPACK's potri, by blocks of kBlock for Eigen's GEMM and triangular-solve kernels):
  //   L⁻¹ by block columns, each solving only the rows at and below its diagonal block (n³/3 flops);
  //   block row I of the lower triangle of K⁻¹ = L⁻¹(I:, I)ᵀ · L⁻¹(I:, 0:I] (L⁻¹ is zero above its
  //   diagonal, so the sum starts at block I: n³/3 flops). With the Cholesky's n³/3, n³ flops in all.
  constexpr Eigen::Index kBlock = 64;
  Eigen::MatrixXd& linv = ws.linv;
  linv.setZero(n, n);
  for (Eigen::Index j0 = 0; j0 < n; j0 += kBlock) {
    const Eigen::Index b = std::min(kBlock, n - j0);
    const Eigen::Index nb = n - j0;
    auto col = linv.block(j0, j0, nb, b);
    col.topRows(b).setIdentity();
    k.block(j0, j0, nb, nb).triangularView<Eigen::Lower>().solveInPlace(col);
  }
  Eigen::MatrixXd& w = ws.w;  // lower triangle (and the diagonal blocks whole) of ααᵀ − K⁻¹
  w.resize(n, n);
  for (Eigen::Index i0 = 0; i0 < n; i0 += kBlock) {
    const Eigen::Index b = std::min(kBlock, n - i0);
    const Eigen::Index cols = i0 + b;
    auto rows = w.block(i0, 0, b, cols);
    rows.noalias() = alpha.segment(i0, b) * alpha.head(cols).transpose();
    rows.noalias() -= linv.block(i0, i0, n - i0, b).transpose() * linv.block(i0, 0, n - i0, cols);
  }

  // Per column j, the pairs i > j: weights W_ij E_ij, summed alone (σ_f) and against each Δ_d² (ℓ_d).
  Eigen::Map<Eigen::VectorXd> grad(grad_data, d + 2);
  grad.setZero();
  GpVector gl{};
  double gsf = 0.0;
  double trace = 0.0;
  Eigen::ArrayXd& we = ws.we;
  we.resize(n);
  for (Eigen::Index j = 0; j < n; ++j) {
    trace += w(j, j);
    gsf += 0.5 * w(j, j);  // E_jj = 1, counted once; off-diagonal pairs twice below
    const Eigen::Index m = n - j - 1;
    if (m == 0) continue;
    auto wej = we.head(m);
    wej = w.col(j).tail(m).array() * e.col(j).tail(m).array();
    gsf += wej.sum();
    for (Eigen::Index c = 0; c < d; ++c)
      gl[static_cast<std::size_t>(c)] += (wej * (xs.col(c).tail(m).array() - xs(j, c)).square()).sum();
  }
  // The off-diagonal sums above are over i > j, half of Σ_ik; the ½ of Eq. 5.9 cancels that factor 2.
  const GpVector inv_l2 = inverseSquaredLengths(h, static_cast<std::size_t>(d));
  for (Eigen::Index c = 0; c < d; ++c)
    grad(c) = sf2 * inv_l2[static_cast<std::size_t>(c)] * gl[static_cast<std::size_t>(c)];
  // ½·Σ_ik W_ik·2σ_f² E_ik = σ_f² (Σ_diag + 2 Σ_{i>j}) = 2σ_f² (½Σ_diag + Σ_{i>j})
  grad(d) = 2.0 * sf2 * gsf;
  grad(d + 1) = sn2 * trace;
  return lml;
}

}  // namespace gripforce::est::train_detail
