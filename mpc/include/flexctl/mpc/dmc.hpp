#pragma once

/// @file
/// Dynamic matrix control (Hassan et al. 2007, section 3): the immutable `DmcModel` (dynamic
/// matrix, Hessian factor, gain) and the per-run `DmcController` (predicted profiles, past moves).

#include <Eigen/Core>
#include <Eigen/Cholesky>
#include <cstdint>
#include <vector>

#include "flexctl/mpc/params.hpp"
#include "flexctl/mpc/step_model.hpp"

namespace flexctl::mpc {

/// One controlled variable of a DMC controller.
struct CvSpec {
  std::vector<StepModel> models;  ///< step response of this CV to each MV of the controller
  int prediction_horizon = 10;    ///< P [samples]
  double weight = 1.0;            ///< Q entry repeated over the CV's P rows
  double pdt_alpha = 0.0;         ///< alpha of Eq. 32 per sample, in [0, 1)
  PdtShape pdt_shape = PdtShape::kFirstOrder;
};

/// One manipulated variable of a DMC controller.
struct MvSpec {
  int move_horizon = 2;  ///< nu [samples]
  double lambda = 0.0;   ///< move suppression R = lambda I over the MV's nu moves
};

/// alpha = exp(-Ts / tau); tau <= 0 gives 0 (the PDT jumps to the setpoint).
[[nodiscard]] double pdt_alpha(double ts_s, double tau_s) noexcept;

/// PDT value k samples ahead from the measurement y toward the setpoint y_sp (Eq. 32, or the
/// critically damped second order). @note Real-time safe.
[[nodiscard]] double pdt_value(PdtShape shape, double alpha, int k, double y, double y_sp) noexcept;

/// Builds the P x nu dynamic matrix of one (CV, MV) pair (Eq. 25): column m holds a_1..a_{P-m}
/// shifted down by m rows.
[[nodiscard]] Eigen::MatrixXd build_dynamic_matrix(const StepModel& model, int P, int nu);

/// The immutable part of a DMC controller, built once: the stacked dynamic matrix A
/// (rows by CV, columns by MV, Eq. 26), Q, R, the LDLT factor of H = A^T Q A + R and the gain
/// K = H^-1 A^T Q. Shared read-only by the controllers that run it.
///
/// @throws std::invalid_argument on inconsistent specs (model lengths, horizons longer than the
/// model, non-positive-definite H) with the numbers in the message. Not real-time safe.
class DmcModel {
 public:
  DmcModel(std::vector<CvSpec> cvs, std::vector<MvSpec> mvs);

  [[nodiscard]] int n_cv() const noexcept { return static_cast<int>(cvs_.size()); }
  [[nodiscard]] int n_mv() const noexcept { return static_cast<int>(mvs_.size()); }
  [[nodiscard]] const CvSpec& cv(int i) const { return cvs_[static_cast<std::size_t>(i)]; }
  [[nodiscard]] const MvSpec& mv(int j) const { return mvs_[static_cast<std::size_t>(j)]; }
  /// Nm, the step-model length shared by every pair.
  [[nodiscard]] Eigen::Index model_length() const noexcept { return model_length_; }
  /// Sum of the CVs' prediction horizons (rows of A).
  [[nodiscard]] Eigen::Index rows() const noexcept { return A_.rows(); }
  /// Sum of the MVs' move horizons (columns of A).
  [[nodiscard]] Eigen::Index cols() const noexcept { return A_.cols(); }
  /// First row of CV i in A and in the error vector.
  [[nodiscard]] Eigen::Index row_offset(int i) const { return row_offset_[static_cast<std::size_t>(i)]; }
  /// Column of the first move of MV j in A.
  [[nodiscard]] Eigen::Index col_offset(int j) const { return col_offset_[static_cast<std::size_t>(j)]; }

  /// Dynamic matrix A, rows() x cols().
  [[nodiscard]] const Eigen::MatrixXd& A() const noexcept { return A_; }
  /// Diagonal of Q, rows().
  [[nodiscard]] const Eigen::VectorXd& q() const noexcept { return q_; }
  /// Diagonal of R, cols().
  [[nodiscard]] const Eigen::VectorXd& r() const noexcept { return r_; }
  /// Hessian H = A^T Q A + R, cols() x cols().
  [[nodiscard]] const Eigen::MatrixXd& hessian() const noexcept { return H_; }
  /// LDLT factor of H (used by the constrained solve).
  [[nodiscard]] const Eigen::LDLT<Eigen::MatrixXd>& hessian_factor() const noexcept { return ldlt_; }
  /// 2-norm condition number of H, from its eigenvalues.
  [[nodiscard]] double hessian_condition() const noexcept { return condition_; }
  /// Full gain K = H^-1 A^T Q, cols() x rows().
  [[nodiscard]] const Eigen::MatrixXd& gain() const noexcept { return K_; }
  /// Rows of K giving each MV's first move, n_mv() x rows().
  [[nodiscard]] const Eigen::MatrixXd& first_move_gain() const noexcept { return K1_; }
  /// Coefficients of pair (i, j) padded with a_0 = 0: a_0..a_Nm, Nm + 1 entries.
  [[nodiscard]] const Eigen::VectorXd& padded(int i, int j) const {
    return padded_[static_cast<std::size_t>(i * n_mv() + j)];
  }
  /// Tail slope of pair (i, j) per sample beyond Nm (0 unless the model integrates).
  [[nodiscard]] double slope(int i, int j) const noexcept {
    return slopes_[static_cast<std::size_t>(i * n_mv() + j)];
  }

 private:
  std::vector<CvSpec> cvs_;
  std::vector<MvSpec> mvs_;
  Eigen::Index model_length_ = 0;
  std::vector<Eigen::Index> row_offset_, col_offset_;
  std::vector<Eigen::VectorXd> padded_;
  std::vector<double> slopes_;
  Eigen::MatrixXd A_, H_, K_, K1_;
  Eigen::VectorXd q_, r_;
  Eigen::LDLT<Eigen::MatrixXd> ldlt_;
  double condition_ = 0.0;
};

/// Per-run state of a DMC controller: one predicted-output profile per CV (Nm + 1 samples, a
/// ring with a scalar bias so neither the shift nor the correction touches every sample), the
/// PDT and error workspace, the last applied MVs. Sized from the model at construction; every
/// per-sample method is noexcept and allocation-free.
///
/// Per sample: `correct(y)` (Eqs. 30-31), `compute(y_sp, du)` (Eqs. 32, 36), then
/// `commit(du_applied)` with the moves the actuators really received, which adds their step
/// responses to the profiles and shifts them one sample (Eq. 29 kept in recursive form).
class DmcController {
 public:
  explicit DmcController(const DmcModel& model);

  [[nodiscard]] const DmcModel& model() const noexcept { return *model_; }

  /// Bumpless arm: every profile sample equals the measured output y (n_cv), no past moves.
  /// @note Real-time safe.
  void reset(const Eigen::Ref<const Eigen::VectorXd>& y) noexcept;

  /// Disturbance correction: d_i = y_i - yhat_i(t|t-1) added to CV i's whole profile.
  /// @note Real-time safe.
  void correct(const Eigen::Ref<const Eigen::VectorXd>& y) noexcept;

  /// Unconstrained first moves du (n_mv) toward the setpoints y_sp (n_cv) from the corrected
  /// profile, measured y (n_cv) for the PDT. @note Real-time safe.
  void compute(const Eigen::Ref<const Eigen::VectorXd>& y,
               const Eigen::Ref<const Eigen::VectorXd>& y_sp, Eigen::Ref<Eigen::VectorXd> du) noexcept;

  /// Commits the applied moves du (n_mv) and advances the profiles one sample.
  /// @note Real-time safe.
  void commit(const Eigen::Ref<const Eigen::VectorXd>& du) noexcept;

  /// Predicted output of CV i, k samples ahead (0 <= k <= Nm), from past moves and corrections.
  /// @note Real-time safe.
  [[nodiscard]] double predicted(int i, Eigen::Index k) const noexcept;

  /// Error vector s - f of the last `compute` (rows()), for the constrained solve.
  [[nodiscard]] const Eigen::VectorXd& error() const noexcept { return e_; }

  /// Last correction d per CV (n_cv).
  [[nodiscard]] const Eigen::VectorXd& last_correction() const noexcept { return d_; }

 private:
  const DmcModel* model_;
  Eigen::Index length_;               // Nm + 1 samples per profile ring
  Eigen::Index head_ = 0;             // ring index of yhat(t|.)
  Eigen::MatrixXd profile_;           // length_ x n_cv, stored without the bias
  Eigen::VectorXd bias_;              // n_cv: accumulated corrections
  Eigen::VectorXd moves_sum_;         // n_mv: sum of all committed moves (drives the tails)
  Eigen::VectorXd d_;                 // n_cv
  Eigen::VectorXd e_;                 // rows(): s - f
};

}  // namespace flexctl::mpc
