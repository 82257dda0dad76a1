// SPDX-License-Identifier: MIT
#pragma once
// The run-time GP predictor of one jaw: GPML Algorithm 2.1 lines 4–6 on storage sized once at load time
// (within kGpMaxPoints), with no heap allocation, no exceptions and no I/O per prediction. The kernel and the
// scaled input are those of estimators/gp_kernel.hpp:
//
// clang-format off
//   z      = (x − μ_x) / (s_x ℓ)              (standardised and length-scaled input)
//   k*_i   = σ_f² exp(−½ |z − z_i|²)
//   mean   = μ_y + s_y · k*ᵀα                 (Alg. 2.1 line 4)
//   v      = L⁻¹ k*                           (line 5, forward substitution)
//   var_f  = max(0, σ_f² − vᵀv)               (line 6, the latent variance, clamped at 0)
//   σ      = s_y · κ · √(var_f + σ_m²)        (σ of the *true* force: κ and σ_m of GpJawModel, calibrated
//                                              by blocked CV at training; σ_m² = σ_n² − sensor noise²)
// clang-format on
//
// Variance modes:
//   kExact    — float64 L, blocked forward substitution (8 rows per pass over v): exact to rounding.
//   kFloat32  — float32 copy of L⁻¹ (computed in float64 at load), v = L⁻¹k* as a triangular mat-vec of
//               float32 products with float32 accumulation (≤ N/16 + 2 terms per SIMD lane). Half the bytes
//               per cycle. Its error is bounded a priori at load (Higham §3.1, u = 2⁻²⁴):
//               |δv_i| ≤ ε_i = u (T_i + 4)·1.01·σ_f²·Σ_j |(L⁻¹)_ij|, so |δ(vᵀv)| ≤ 2‖v‖‖ε‖ + ‖ε‖² with
//               ‖v‖ ≤ σ_f (vᵀv ≤ k** = σ_f²); latentVarianceBound() returns that bound in N², load() checks
//               it at a deterministic sample of training inputs and box points (O(N²) each, 64 in all)
//               and the tests check it on random inputs.
//   kGrid     — constant time: var_f tabulated at load on a regular grid over the training box (range with
//               margin) in z space and interpolated by tensor-product Catmull-Rom cubics (16 nodes for D = 2,
//               64 for D = 3; D = 4 is refused). The spacing starts at 0.5 in z (the SE kernel varies on the
//               scale 1) and is halved until |σ_grid − σ_exact| ≤ kGridSigmaTolerance·σ_n·s_y / 2 on a dense
//               check set; outside the box σ is the prior s_y·√(σ_f² + σ_n²) (the point is OOD already).
//               docs/gp.md gives the design and its costs.
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "estimators/gp_model.hpp"

namespace gripforce::est {

enum class GpVarianceMode : std::uint8_t { kExact, kFloat32, kGrid };

/// The variance modes' names in configuration and on the command line: "exact", "float32", "grid".
[[nodiscard]] const char* toString(GpVarianceMode mode) noexcept;
/// Parses a name of toString(); false (and `mode` untouched) for any other string.
[[nodiscard]] bool parseVarianceMode(const std::string& name, GpVarianceMode& mode) noexcept;

/// kGrid's stated error bound: |σ_grid − σ_exact| ≤ this fraction of the measured-force noise σ_n·s_y.
inline constexpr double kGridSigmaTolerance = 0.01;
/// kGrid's largest table per jaw [nodes]; a model that needs more to meet the bound is refused in kGrid.
inline constexpr std::size_t kGridMaxNodes = std::size_t{1} << 18;

struct GpPrediction {
  double mean_n = 0.0;               ///< predictive mean of the grip force [N]
  double latent_sd_n = 0.0;          ///< σ of the latent force f(x*) [N]
  double sigma_n = 0.0;              ///< σ of a measured force, √(var_f + σ_n²)·s_y [N]
  bool out_of_range = false;         ///< an input is outside the training range plus margin
  bool out_of_distribution = false;  ///< out_of_range or latent σ above the model's threshold
};

class GpJawPredictor {
 public:
  /// Copies and prepares a model (allocates; call at load, never on the real-time path). On failure returns
  /// false with a message and leaves the predictor unloaded.
  [[nodiscard]] bool load(const GpJawModel& model, GpVarianceMode mode, std::string& error);

  [[nodiscard]] bool loaded() const { return n_ > 0; }
  [[nodiscard]] std::size_t size() const { return n_; }
  [[nodiscard]] std::size_t dims() const { return d_; }
  [[nodiscard]] GpVarianceMode mode() const { return mode_; }
  /// A priori bound on |var_f(float32) − var_f(exact)| [N²] (0 in kExact mode).
  [[nodiscard]] double latentVarianceBound() const { return var_bound_n2_; }
  /// kGrid: worst |σ_grid − σ_exact| [N] seen on the check set at load (0 in the other modes).
  [[nodiscard]] double gridCheckedErrorN() const { return grid_err_n_; }
  /// kGrid: grid spacing in z units (scaled inputs) and nodes of the table (0 in the other modes).
  [[nodiscard]] double gridSpacing() const { return grid_h_; }
  [[nodiscard]] std::size_t gridNodes() const { return grid_.size(); }
  /// Bytes of variance factor streamed per prediction (kGrid: the whole table, of which 4^D are read).
  [[nodiscard]] std::size_t factorBytes() const;

  /// One prediction of a raw input (first dims() entries used). Real-time safe: no allocation.
  void predict(const GpVector& x_raw, GpPrediction& out) noexcept;

  /// The predictive mean alone [N] (Alg. 2.1 line 4; O(N·D), none of the O(N²) variance), equal bit for bit
  /// to predict()'s mean_n; no range check. What GP2UKF/GP3UKF evaluate at their sigma points. Real-time
  /// safe: no allocation (it shares predict()'s scratch row, so it is not const).
  [[nodiscard]] double predictMean(const GpVector& x_raw) noexcept;

 private:
  std::size_t n_ = 0;
  std::size_t d_ = 0;
  GpVarianceMode mode_ = GpVarianceMode::kExact;
  GpVector shift_{};           ///< μ_x
  GpVector scale_{};           ///< 1 / (s_x ℓ): scaledInputFactor
  GpVector lo_{};              ///< lowest accepted raw input (range with margin)
  GpVector hi_{};              ///< highest accepted raw input
  double sf2_ = 0.0;           ///< σ_f²
  double sn2_ = 0.0;           ///< σ_n²
  double true_scale2_ = 1.0;   ///< κ²
  double model_noise2_ = 0.0;  ///< σ_m²: the model-error part of σ_n² (standardised)
  double y_mean_n_ = 0.0;
  double y_scale_n_ = 1.0;
  double ood_sd_n_ = 0.0;
  double var_bound_n2_ = 0.0;
  std::size_t np_ = 0;            ///< N padded to a multiple of 8
  std::vector<double> z_;         ///< D×N_padded scaled training inputs, dim-major
  std::vector<double> alpha_;     ///< N
  std::vector<std::size_t> row_;  ///< N+1 row offsets into the padded packed factor
  std::vector<double> l_off_;     ///< kExact: strictly-lower rows of L, each padded to a multiple of 8
  std::vector<double> l_rdiag_;   ///< kExact: 1 / L_ii
  std::vector<float> linv_f32_;   ///< kFloat32: rows of L⁻¹ incl. diagonal, padded to a multiple of 8
  std::vector<double> k_;         ///< scratch k*, padded
  std::vector<float> k32_;        ///< kFloat32: scratch k* rounded to float32
  std::vector<double> v_;         ///< scratch v, padded
  // kGrid: var_f (standardised) at nodes zlo_ + (i − 1)·h_ per dimension, i = 0..cells + 2, last dim fastest.
  std::vector<double> grid_;
  GpVector zlo_{};                                     ///< kGrid: scaled lower corner of the box
  GpVector grid_inv_h_{};                              ///< kGrid: 1 / spacing per dimension
  std::array<std::size_t, kGpMaxDims> grid_cells_{};   ///< kGrid: cells per dimension
  std::array<std::size_t, kGpMaxDims> grid_stride_{};  ///< kGrid: node stride per dimension
  double grid_h_ = 0.0;
  double grid_err_n_ = 0.0;

  bool buildGrid(const GpJawModel& m, std::string& error);
  /// σ of the true force [N] of a standardised latent variance.
  [[nodiscard]] double trueForceSdN(double var_s) const noexcept;
  [[nodiscard]] double gridVariance(const GpVector& z) const noexcept;
};

}  // namespace gripforce::est
