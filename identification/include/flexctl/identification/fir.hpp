#pragma once

/// @file
/// Regularised least-squares FIR fitting with Toeplitz normal equations.
///
/// Model: y(t) = sum_{k=1..n} h_k u(t - k) + sum_j b_j X_j(t) + e(t) for rows t in
/// [first_row, L), with u = 0 before the record and optional unpenalised extra regressors X
/// (identification uses a constant and a trend for the baseline, and the integrated input, so
/// that its coefficient is the slope of an integrating CV and h only the part of the velocity
/// response that decays). When u is also 0 on the last n samples of the record (every
/// identification record ends at rest), U^T U is exactly the Toeplitz matrix of the input
/// autocorrelation: it is formed by correlations in O(nnz(u) n) and the ridge (Tikhonov)
/// system (U^T U + lambda I) h = U^T y is solved by Levinson's recursion in O(n^2), which also
/// gives tr((U^T U + lambda I)^-1) and so the generalised cross-validation score
/// GCV(lambda) = N rss / (N - dof)^2 (dof = tr of the hat matrix) at O(n^2) per lambda. The extra
/// regressors border the system; their p x p Schur complement costs p more right-hand sides. At
/// n = 3000 a Cholesky factorisation costs n^3 / 3 = 9e9 flops (about 1.8 s here) per lambda;
/// a Levinson pass about 5e7.
///
/// Levinson's recursion on a symmetric positive-definite Toeplitz matrix is weakly stable
/// (Cybenko 1980): its error is bounded like that of Cholesky times a modest factor of the
/// condition number, which the ridge term bounds by (|T| + lambda) / lambda. The tests compare
/// it with a dense Cholesky solve.

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

namespace flexctl::identification {

/// Solution of (T + lambda I) X = B for a symmetric Toeplitz T.
struct ToeplitzSolution {
  Eigen::MatrixXd x;           ///< n x m solutions
  double trace_inverse = 0.0;  ///< tr((T + lambda I)^-1)
};

/// Solves (T + lambda I) X = B by Levinson's recursion; T is symmetric Toeplitz with first
/// column `t` (n). B is n x m. O(n^2 (m + 2)) flops, O(n (m + 2)) memory.
/// @throws std::invalid_argument on size mismatch, non-finite input or lambda < 0;
/// std::domain_error if T + lambda I is not positive definite (a prediction-error variance
/// <= 0 appears). @note Not real-time safe (allocates).
[[nodiscard]] ToeplitzSolution solve_toeplitz(const Eigen::VectorXd& t, double lambda,
                                              const Eigen::MatrixXd& b);

/// Normal equations of the FIR model above for m targets sharing one input.
struct FirNormalEquations {
  Eigen::VectorXd r;      ///< n: r(j) = sum_s u(s) u(s + j), first column of U^T U
  Eigen::MatrixXd c;      ///< n x m: (U^T y)_k = sum_t y(t) u(t - k), k = 1..n
  Eigen::VectorXd yy;     ///< m: sum over the rows of y(t)^2
  Eigen::Index rows = 0;  ///< N, equations per target
  /// Extra regressors X (L x p, p = 0 when absent): q_kj = sum_t X_j(t) u(t - k), n x p.
  Eigen::MatrixXd q;
  Eigen::MatrixXd xx;  ///< p x p: X^T X over the rows
  Eigen::MatrixXd cx;  ///< p x m: X^T y over the rows

  /// p, the number of extra regressors.
  [[nodiscard]] Eigen::Index extras() const noexcept { return q.cols(); }
  /// The same equations with only the extra regressors `keep` (indices into 0..p-1), and each
  /// target y_j replaced by y_j - sum_i b(i, j) X_i for the dropped ones with `fixed` = b
  /// (p x m; rows of kept regressors are ignored). Used to fit with a coefficient held.
  [[nodiscard]] FirNormalEquations reduced(const std::vector<Eigen::Index>& keep,
                                           const Eigen::MatrixXd& fixed) const;
};

/// Forms the normal equations of `y` (L x m, one column per target) on input `u` (L) with n
/// coefficients, rows [first_row, L) and the extra regressors `x` (L x p, p may be 0).
/// @throws std::invalid_argument unless u is 0 before first_row - 1 and on the last n samples
/// (the conditions under which U^T U is exactly Toeplitz), n >= 1, L - first_row >= n + 1 and
/// all data are finite.
[[nodiscard]] FirNormalEquations fir_normal_equations(std::span<const double> u,
                                                      const Eigen::MatrixXd& y, Eigen::Index n,
                                                      Eigen::Index first_row,
                                                      const Eigen::MatrixXd& x = {});

/// How the ridge weight lambda is chosen.
enum class LambdaRule : std::uint8_t {
  kGcv,    ///< minimise GCV over log10(lambda / r(0)) in [min_log10, max_log10]
  kFixed,  ///< lambda = fixed_relative * r(0)
};

struct FirOptions {
  LambdaRule rule = LambdaRule::kGcv;
  double fixed_relative = 1e-6;  ///< kFixed: lambda / r(0) [-]
  double min_log10 = -8.0;       ///< kGcv: smallest log10(lambda / r(0)) tried
  double max_log10 = 2.0;        ///< kGcv: largest log10(lambda / r(0)) tried
};

/// One fitted target.
struct FirFit {
  Eigen::VectorXd h;      ///< n coefficients h_1..h_n [target units per input unit]
  Eigen::VectorXd extra;  ///< p coefficients b of the extra regressors
  /// Cov(b) / sigma^2 of the ridge estimate (sigma^2 the residual variance), p x p.
  Eigen::MatrixXd extra_covariance_factor;
  double lambda = 0.0;  ///< ridge weight used (absolute, units of r)
  double rss = 0.0;     ///< residual sum of squares over the rows
  double dof = 0.0;     ///< tr(H): effective number of fitted parameters
  double gcv = 0.0;     ///< N rss / (N - dof)^2 at lambda

  /// Residual variance estimate rss / (N - dof) for N rows.
  [[nodiscard]] double residual_variance(Eigen::Index rows) const noexcept;
};

/// Fits every target of `eq` (m fits), each with its own lambda under kGcv: the grid is shared
/// (one Levinson pass per grid point serves every target), then each minimum is refined by
/// golden-section search on log10 lambda.
/// @throws std::invalid_argument on bad options; std::domain_error on an input with no energy
/// or extra regressors that are (nearly) dependent on each other or the FIR part.
/// @note Not real-time safe.
[[nodiscard]] std::vector<FirFit> fit_fir(const FirNormalEquations& eq,
                                          const FirOptions& options = {});

}  // namespace flexctl::identification
