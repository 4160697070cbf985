#include "flexctl/identification/fir.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace flexctl::identification {
namespace {

/// Grid spacing of the GCV search [decades]; the golden-section refinement then brackets the
/// best grid point by one spacing on each side.
constexpr double kGridStepLog10 = 0.5;
/// Golden-section iterations: the one-decade bracket shrinks by 0.618 per step to 0.008 decade,
/// far below where GCV's minimum is flat.
constexpr int kGoldenIterations = 10;

using ConstMap = Eigen::Map<const Eigen::VectorXd>;
using Map = Eigen::Map<Eigen::VectorXd>;

/// Levinson's recursion (Golub and Van Loan, Algorithm 4.7.3) on the normalised matrix
/// T / t0, all right-hand sides at once. The Durbin vectors y^(k) give the factorisation
/// T^-1 = W diag(1 / beta_k) W^T with columns w_k = [J y^(k); 1; 0], so
/// tr(T^-1) = sum_k (1 + |y^(k)|^2) / beta_k comes out of the same pass.
ToeplitzSolution levinson(const Eigen::VectorXd& t, double lambda, const Eigen::MatrixXd& b) {
  const Eigen::Index n = t.size();
  const Eigen::Index m = b.cols();
  const double t0 = t(0) + lambda;
  if (!(t0 > 0.0)) throw std::domain_error("Toeplitz matrix is not positive definite: t0 <= 0");
  ToeplitzSolution out;
  out.x = b / t0;  // the normalised right-hand sides until the solutions replace them
  if (n == 1) {
    out.trace_inverse = 1.0 / t0;
    return out;
  }
  // rho_rev[p] = t(n - p) / t0 for p = 0..n-1, so that sum_{l<k} rho[k - l] v[l] is the forward
  // dot product of rho_rev[n-k .. n-1] with v[0 .. k-1] (contiguous, vectorised by Eigen).
  Eigen::VectorXd rho_rev(n);
  for (Eigen::Index p = 0; p < n; ++p) rho_rev(p) = p == 0 ? 0.0 : t(n - p) / t0;
  Eigen::VectorXd y = Eigen::VectorXd::Zero(n);   // Durbin vector y^(k), forward
  Eigen::VectorXd yr = Eigen::VectorXd::Zero(n);  // the same reversed: yr[i] = y[k-1-i]
  Eigen::MatrixXd x = Eigen::MatrixXd::Zero(n, m);
  x.row(0) = out.x.row(0);
  const double rho1 = t(1) / t0;
  y(0) = -rho1;
  yr(0) = -rho1;
  double alpha = -rho1;
  double beta = 1.0;
  double yy = rho1 * rho1;
  double trace = 1.0;
  for (Eigen::Index k = 1; k < n; ++k) {
    beta *= (1.0 - alpha) * (1.0 + alpha);
    if (!(beta > 0.0) || !std::isfinite(beta)) {
      throw std::domain_error("Toeplitz matrix is not positive definite (prediction error " +
                              std::to_string(beta) + " at order " + std::to_string(k) + ")");
    }
    trace += (1.0 + yy) / beta;
    const ConstMap rho_k(rho_rev.data() + (n - k), k);
    const ConstMap yr_k(yr.data(), k);
    for (Eigen::Index j = 0; j < m; ++j) {
      Map xj(x.col(j).data(), k + 1);
      const double mu = (out.x(k, j) - rho_k.dot(xj.head(k))) / beta;
      xj.head(k) += mu * yr_k;
      xj(k) = mu;
    }
    if (k < n - 1) {
      Map y_k(y.data(), k + 1);
      alpha = (-t(k + 1) / t0 - rho_k.dot(y_k.head(k))) / beta;
      y_k.head(k) += alpha * yr_k;
      y_k(k) = alpha;
      Map(yr.data(), k + 1) = y_k.reverse();
      yy = y_k.squaredNorm();
    }
  }
  out.x = std::move(x);
  out.trace_inverse = trace / t0;
  return out;
}

struct Score {
  double gcv = std::numeric_limits<double>::infinity();
  FirFit fit;
};

/// Fits at one lambda; `targets` are columns of eq.c. With p extra regressors the right-hand
/// sides are [c_targets, q] and the bordered system
///   [R + lambda I, q; q^T, xx] [h; b] = [c; cx]
/// is solved through the Schur complement S = xx - q^T P2 (P1 = (R + lambda I)^-1 c,
/// P2 = (R + lambda I)^-1 q): b = S^-1 (cx - q^T P1), h = P1 - P2 b. The FIR block of the inverse
/// is (R + lambda I)^-1 + P2 S^-1 P2^T, hence dof = n + p - lambda (tr((R + lambda I)^-1) +
/// tr(S^-1 P2^T P2)) and Cov(b) / sigma^2 = S^-1 - lambda S^-1 P2^T P2 S^-1.
std::vector<Score> solve_at(const FirNormalEquations& eq, const std::vector<Eigen::Index>& targets,
                            double lambda) {
  const Eigen::Index n = eq.r.size();
  const Eigen::Index p = eq.extras();
  const auto m = static_cast<Eigen::Index>(targets.size());
  Eigen::MatrixXd rhs(n, m + p);
  for (Eigen::Index j = 0; j < m; ++j) rhs.col(j) = eq.c.col(targets[static_cast<std::size_t>(j)]);
  if (p > 0) rhs.rightCols(p) = eq.q;
  const ToeplitzSolution s = levinson(eq.r, lambda, rhs);
  const double rows = static_cast<double>(eq.rows);
  double dof = static_cast<double>(n) - lambda * s.trace_inverse;
  Eigen::LDLT<Eigen::MatrixXd> schur;
  Eigen::MatrixXd cov;
  if (p > 0) {
    const auto p2 = s.x.rightCols(p);
    const Eigen::MatrixXd sm = eq.xx - eq.q.transpose() * p2;
    schur.compute(sm);
    const double floor = 1e-12 * eq.xx.diagonal().maxCoeff();
    if (schur.info() != Eigen::Success || !(schur.vectorD().minCoeff() > floor)) {
      throw std::domain_error(
          "the extra regressors are (nearly) dependent on each other or on "
          "the FIR part");
    }
    const Eigen::MatrixXd s_inv = schur.solve(Eigen::MatrixXd::Identity(p, p));
    const Eigen::MatrixXd p2tp2 = p2.transpose() * p2;
    dof += static_cast<double>(p) - lambda * (s_inv * p2tp2).trace();
    cov = s_inv - lambda * s_inv * p2tp2 * s_inv;
  }
  std::vector<Score> out(static_cast<std::size_t>(m));
  for (Eigen::Index j = 0; j < m; ++j) {
    const Eigen::Index tj = targets[static_cast<std::size_t>(j)];
    FirFit& f = out[static_cast<std::size_t>(j)].fit;
    f.lambda = lambda;
    f.dof = dof;
    double explained = 0.0;
    if (p > 0) {
      f.extra = schur.solve(eq.cx.col(tj) - eq.q.transpose() * s.x.col(j));
      f.h = s.x.col(j) - s.x.rightCols(p) * f.extra;
      f.extra_covariance_factor = cov;
      explained = f.h.dot(eq.c.col(tj)) + f.extra.dot(eq.cx.col(tj));
    } else {
      f.h = s.x.col(j);
      f.extra.resize(0);
      f.extra_covariance_factor.resize(0, 0);
      explained = f.h.dot(eq.c.col(tj));
    }
    // The normal equations give beta^T X^T X beta = beta^T X^T y - lambda |h|^2, hence
    // rss = y^T y - 2 beta^T X^T y + beta^T X^T X beta = y^T y - beta^T X^T y - lambda |h|^2.
    f.rss = std::max(eq.yy(tj) - explained - lambda * f.h.squaredNorm(), 0.0);
    const double denom = rows - dof;
    f.gcv = denom > 0.0 ? rows * f.rss / (denom * denom) : std::numeric_limits<double>::infinity();
    out[static_cast<std::size_t>(j)].gcv = f.gcv;
  }
  return out;
}

}  // namespace

double FirFit::residual_variance(Eigen::Index rows) const noexcept {
  const double left = static_cast<double>(rows) - dof;
  return left > 0.0 ? rss / left : 0.0;
}

ToeplitzSolution solve_toeplitz(const Eigen::VectorXd& t, double lambda, const Eigen::MatrixXd& b) {
  if (t.size() < 1 || b.rows() != t.size()) {
    throw std::invalid_argument("solve_toeplitz: first column has " + std::to_string(t.size()) +
                                " entries, right-hand side " + std::to_string(b.rows()) + " rows");
  }
  if (!t.allFinite() || !b.allFinite() || !std::isfinite(lambda) || lambda < 0.0) {
    throw std::invalid_argument("solve_toeplitz: non-finite input or negative lambda");
  }
  return levinson(t, lambda, b);
}

FirNormalEquations fir_normal_equations(std::span<const double> u, const Eigen::MatrixXd& y,
                                        Eigen::Index n, Eigen::Index first_row,
                                        const Eigen::MatrixXd& x) {
  const auto length = static_cast<Eigen::Index>(u.size());
  const Eigen::Index p = x.cols();
  if (y.rows() != length || (p > 0 && x.rows() != length)) {
    throw std::invalid_argument("fir_normal_equations: input has " + std::to_string(length) +
                                " samples, targets " + std::to_string(y.rows()) +
                                ", extra regressors " + std::to_string(x.rows()));
  }
  if (n < 1 || first_row < 1 || length - first_row < n + p + 1) {
    throw std::invalid_argument("fir_normal_equations: " + std::to_string(n) +
                                " coefficients need more rows; the record has " +
                                std::to_string(length) + " samples from row " +
                                std::to_string(first_row));
  }
  for (Eigen::Index s = 0; s < length; ++s) {
    const double v = u[static_cast<std::size_t>(s)];
    if (!std::isfinite(v)) {
      throw std::invalid_argument("fir_normal_equations: input sample " + std::to_string(s) +
                                  " is not finite");
    }
    if (v != 0.0 && (s < first_row - 1 || s >= length - n)) {
      throw std::invalid_argument(
          "fir_normal_equations: input sample " + std::to_string(s) + " is " + std::to_string(v) +
          "; the input must be 0 before sample " + std::to_string(first_row - 1) +
          " and on the last " + std::to_string(n) +
          " samples (the record must start and end at rest)");
    }
  }
  if (!y.allFinite() || !x.allFinite()) {
    throw std::invalid_argument("fir_normal_equations: non-finite target or extra regressor");
  }

  FirNormalEquations eq;
  eq.rows = length - first_row;
  eq.r = Eigen::VectorXd::Zero(n);
  eq.c = Eigen::MatrixXd::Zero(n, y.cols());
  const auto y_rows = y.middleRows(first_row, eq.rows);
  eq.yy = y_rows.colwise().squaredNorm().transpose();
  eq.q = Eigen::MatrixXd::Zero(n, p);
  if (p > 0) {
    const auto x_rows = x.middleRows(first_row, eq.rows);
    eq.xx = x_rows.transpose() * x_rows;
    eq.cx = x_rows.transpose() * y_rows;
  } else {
    eq.xx.resize(0, 0);
    eq.cx.resize(0, y.cols());
  }
  // Only the non-zero input samples contribute: a pulse plan has a few hundred of them.
  for (Eigen::Index s = 0; s < length; ++s) {
    const double us = u[static_cast<std::size_t>(s)];
    if (us == 0.0) continue;
    const Eigen::Index jmax = std::min(n, length - s);
    eq.r.head(jmax) += us * ConstMap(u.data() + s, jmax);
    // c_k = sum_t y(t) u(t - k): sample s feeds row t = s + k, k = 1..n.
    const Eigen::Index kmax = std::min(n, length - 1 - s);
    eq.c.topRows(kmax) += us * y.middleRows(s + 1, kmax);
    if (p > 0) eq.q.topRows(kmax) += us * x.middleRows(s + 1, kmax);
  }
  return eq;
}

FirNormalEquations FirNormalEquations::reduced(const std::vector<Eigen::Index>& keep,
                                               const Eigen::MatrixXd& fixed) const {
  const Eigen::Index p = extras();
  if (fixed.rows() != p || fixed.cols() != c.cols()) {
    throw std::invalid_argument("FirNormalEquations::reduced: fixed must be p x m");
  }
  std::vector<bool> kept(static_cast<std::size_t>(p), false);
  for (const Eigen::Index k : keep) {
    if (k < 0 || k >= p) throw std::invalid_argument("FirNormalEquations::reduced: bad index");
    kept[static_cast<std::size_t>(k)] = true;
  }
  FirNormalEquations out;
  out.r = r;
  out.rows = rows;
  out.c = c;
  out.yy = yy;
  // y' = y - sum_{i dropped} b_i X_i: c' = c - q_i b_i, yy' = yy - 2 b^T cx + b^T xx b (over the
  // dropped rows of b), cx'_k = cx_k - xx_{k,i} b_i.
  Eigen::MatrixXd b = fixed;
  for (Eigen::Index i = 0; i < p; ++i) {
    if (kept[static_cast<std::size_t>(i)]) b.row(i).setZero();
  }
  out.c -= q * b;
  for (Eigen::Index j = 0; j < c.cols(); ++j) {
    out.yy(j) += -2.0 * b.col(j).dot(cx.col(j)) + b.col(j).dot(xx * b.col(j));
  }
  const auto kp = static_cast<Eigen::Index>(keep.size());
  out.q.resize(r.size(), kp);
  out.xx.resize(kp, kp);
  out.cx.resize(kp, c.cols());
  const Eigen::MatrixXd cx_adjusted = cx - xx * b;
  for (Eigen::Index a = 0; a < kp; ++a) {
    const Eigen::Index ia = keep[static_cast<std::size_t>(a)];
    out.q.col(a) = q.col(ia);
    out.cx.row(a) = cx_adjusted.row(ia);
    for (Eigen::Index bb = 0; bb < kp; ++bb) {
      out.xx(a, bb) = xx(ia, keep[static_cast<std::size_t>(bb)]);
    }
  }
  return out;
}

std::vector<FirFit> fit_fir(const FirNormalEquations& eq, const FirOptions& options) {
  const Eigen::Index n = eq.r.size();
  const Eigen::Index m = eq.c.cols();
  const Eigen::Index p = eq.extras();
  if (n < 1 || eq.c.rows() != n || eq.yy.size() != m || eq.q.rows() != n || eq.xx.rows() != p ||
      eq.xx.cols() != p || eq.cx.rows() != p || eq.cx.cols() != m) {
    throw std::invalid_argument("fit_fir: inconsistent normal equations");
  }
  if (!(eq.r(0) > 0.0)) throw std::domain_error("fit_fir: the input has no energy (r(0) = 0)");
  const double scale = eq.r(0);
  std::vector<Eigen::Index> all(static_cast<std::size_t>(m));
  for (Eigen::Index j = 0; j < m; ++j) all[static_cast<std::size_t>(j)] = j;
  std::vector<FirFit> fits(static_cast<std::size_t>(m));

  if (options.rule == LambdaRule::kFixed) {
    if (!std::isfinite(options.fixed_relative) || options.fixed_relative < 0.0) {
      throw std::invalid_argument("fit_fir: fixed_relative must be a finite number >= 0");
    }
    const std::vector<Score> s = solve_at(eq, all, options.fixed_relative * scale);
    for (Eigen::Index j = 0; j < m; ++j) {
      fits[static_cast<std::size_t>(j)] = s[static_cast<std::size_t>(j)].fit;
    }
    return fits;
  }

  if (!std::isfinite(options.min_log10) || !std::isfinite(options.max_log10) ||
      options.max_log10 < options.min_log10) {
    throw std::invalid_argument("fit_fir: GCV range must satisfy min_log10 <= max_log10");
  }
  std::vector<double> best_e(static_cast<std::size_t>(m), options.min_log10);
  std::vector<double> best_gcv(static_cast<std::size_t>(m),
                               std::numeric_limits<double>::infinity());
  const auto consider = [&](Eigen::Index j, double e, const Score& s) {
    const auto idx = static_cast<std::size_t>(j);
    if (s.gcv < best_gcv[idx]) {
      best_gcv[idx] = s.gcv;
      best_e[idx] = e;
      fits[idx] = s.fit;
    }
  };
  // Shared grid: one Levinson pass per point solves every target.
  const int steps =
      static_cast<int>(std::ceil((options.max_log10 - options.min_log10) / kGridStepLog10));
  for (int i = 0; i <= steps; ++i) {
    const double e = std::min(options.min_log10 + kGridStepLog10 * i, options.max_log10);
    try {
      const std::vector<Score> s = solve_at(eq, all, scale * std::pow(10.0, e));
      for (Eigen::Index j = 0; j < m; ++j) consider(j, e, s[static_cast<std::size_t>(j)]);
    } catch (const std::domain_error&) {
      // Too little ridge for the recursion to stay positive definite in floating point: the
      // GCV score there is unusable anyway; larger lambdas follow.
    }
  }
  for (std::size_t idx = 0; idx < best_gcv.size(); ++idx) {
    if (!std::isfinite(best_gcv[idx])) {
      throw std::domain_error(
          "fit_fir: no lambda in the GCV range gave a positive-definite system");
    }
  }
  // Golden-section refinement of each minimum.
  const double golden = 0.5 * (std::sqrt(5.0) - 1.0);
  for (Eigen::Index j = 0; j < m; ++j) {
    const auto idx = static_cast<std::size_t>(j);
    double lo = std::max(best_e[idx] - kGridStepLog10, options.min_log10);
    double hi = std::min(best_e[idx] + kGridStepLog10, options.max_log10);
    if (hi <= lo) continue;
    const std::vector<Eigen::Index> one{j};
    const auto evaluate = [&](double e) {
      try {
        const std::vector<Score> s = solve_at(eq, one, scale * std::pow(10.0, e));
        consider(j, e, s[0]);
        return s[0].gcv;
      } catch (const std::domain_error&) {
        return std::numeric_limits<double>::infinity();
      }
    };
    double x1 = hi - golden * (hi - lo);
    double x2 = lo + golden * (hi - lo);
    double f1 = evaluate(x1);
    double f2 = evaluate(x2);
    for (int it = 0; it < kGoldenIterations; ++it) {
      if (f1 <= f2) {
        hi = x2;
        x2 = x1;
        f2 = f1;
        x1 = hi - golden * (hi - lo);
        f1 = evaluate(x1);
      } else {
        lo = x1;
        x1 = x2;
        f1 = f2;
        x2 = lo + golden * (hi - lo);
        f2 = evaluate(x2);
      }
    }
  }
  return fits;
}

}  // namespace flexctl::identification
