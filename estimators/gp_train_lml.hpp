// SPDX-License-Identifier: MIT
#pragma once
// Internal to gripforce_training: the O(N³) evaluation of the log marginal likelihood and its gradient, in a
// translation unit of its own (gp_train_lml.cpp) so that GRIPFORCE_TRAINING_MARCH can build it for the host's
// vector units. Its interface passes only caller-owned arrays (column-major N×D inputs, N targets) and an
// opaque workspace, never an Eigen object that one side allocates and the other frees: with different -march
// flags, Eigen's heap alignment differs between the two sides. Use estimators/gp_train.hpp instead.
#include <Eigen/Core>
#include <memory>

#include "estimators/gp_model.hpp"

namespace gripforce::est::train_detail {

/// The N×N buffers of one evaluation, kept over an optimiser's evaluations: fresh 2 MB matrices at every
/// evaluation (N = 500) are fresh pages from the kernel each time, about 15 % of the evaluation in page
/// faults.
struct LmlWorkspace;
struct LmlWorkspaceDeleter {
  void operator()(LmlWorkspace* ws) const noexcept;
};
using LmlWorkspacePtr = std::unique_ptr<LmlWorkspace, LmlWorkspaceDeleter>;
[[nodiscard]] LmlWorkspacePtr makeLmlWorkspace();

/// Lower triangle, diagonal included, of E_ik = seCorrelation(Σ_d Δ_d² ℓ_d⁻²) (the SE kernel without σ_f²) of
/// the rows of xs (n×d) into e (n×n, column-major; the strict upper triangle is not written). Column j's rows
/// j..n−1 are contiguous: one vectorised pass per input, then one seCorrelations call.
void seCorrelationLower(const double* xs, Eigen::Index n, Eigen::Index d, const GpHyper& h, double* e);

/// −½ yᵀα − Σ log L_ii − (N/2) log 2π from the Cholesky factor's lower triangle l (n×n) and α = K⁻¹y (GPML
/// Alg. 2.1 line 7); −∞ where that is not finite.
[[nodiscard]] double lmlOfFactor(const double* l, Eigen::Index n, const double* ys, const double* alpha);

/// est::logMarginalLikelihood on arrays: grad (d + 2 entries) receives ∂/∂θ if not null.
[[nodiscard]] double logMarginalLikelihood(const double* xs, Eigen::Index n, Eigen::Index d, const double* ys,
                                           const GpHyper& h, double* grad, LmlWorkspace& ws);

}  // namespace gripforce::est::train_detail
