#pragma once

/// @file
/// The immutable part of dynamic matrix control (Hassan et al. 2007, section 3): CV and MV specs,
/// the PDT, the dynamic matrix, the Hessian factor and the gain.

#include <Eigen/Cholesky>
#include <Eigen/Core>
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
  [[nodiscard]] Eigen::Index row_offset(int i) const {
    return row_offset_[static_cast<std::size_t>(i)];
  }
  /// Column of the first move of MV j in A.
  [[nodiscard]] Eigen::Index col_offset(int j) const {
    return col_offset_[static_cast<std::size_t>(j)];
  }

  /// Dynamic matrix A, rows() x cols().
  [[nodiscard]] const Eigen::MatrixXd& A() const noexcept { return A_; }
  /// Diagonal of Q, rows().
  [[nodiscard]] const Eigen::VectorXd& q() const noexcept { return q_; }
  /// Diagonal of R, cols().
  [[nodiscard]] const Eigen::VectorXd& r() const noexcept { return r_; }
  /// Hessian H = A^T Q A + R, cols() x cols().
  [[nodiscard]] const Eigen::MatrixXd& hessian() const noexcept { return H_; }
  /// LDLT factor of H (used by the constrained solve).
  [[nodiscard]] const Eigen::LDLT<Eigen::MatrixXd>& hessian_factor() const noexcept {
    return ldlt_;
  }
  /// 2-norm condition number of H, from its eigenvalues.
  [[nodiscard]] double hessian_condition() const noexcept { return condition_; }
  /// Smallest eigenvalue of H (> 0), the curvature of its flattest direction.
  [[nodiscard]] double hessian_min_eigenvalue() const noexcept { return lambda_min_; }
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
  double lambda_min_ = 0.0;
};

}  // namespace flexctl::mpc
