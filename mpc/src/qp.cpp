// Dual active-set QP after D. Goldfarb and A. Idnani, "A numerically stable dual method for
// solving strictly convex quadratic programs", Math. Programming 27 (1983) 1-33.
//
// Notation of the paper: H = L L', the active normals N (n x q), L^-1 N = Q [R; 0] with Q
// orthogonal, J = L^-T Q = [J1 J2] (J1 the first q columns). Then J' N = [R; 0], the reduced
// inverse Hessian is J2 J2' and N* = R^-1 J1'. Adding the violated constraint p with normal n_p:
// d = J' n_p, primal step z = J2 d2, dual step r = R^-1 d1. A constraint enters by Givens
// rotations on the columns q..n-1 of J that fold d2 into one entry (the new column of R); one
// leaves by deleting its column of R and restoring the triangle with rotations on adjacent rows,
// applied to the same columns of J.

#include "flexctl/mpc/qp.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string>

#include "flexctl/mpc/text.hpp"

namespace flexctl::mpc {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kEps = std::numeric_limits<double>::epsilon();

// H built as A' Q A + R by a matrix product is symmetric to rounding (~1e-16 relative); a
// relative asymmetry above 1e-10 means a wrong matrix, not rounding.
constexpr double kSymmetryTolerance = 1e-10;

// Upper bound on the settings' relative tolerances: looser than this is not a QP solution.
constexpr double kMaxTolerance = 1e-3;

// Every Givens rotation applied to the kept J loses about eps of orthogonality (J J' drifts from
// H^-1 by that much, relatively). After this many since the last cold start the next solve
// starts cold, which restores J = L^-T exactly: worst case drift 1e6 * n * eps ~ 1e-9 for n = 20.
// At a few rotations per sample that is one forced cold start every few thousand seconds.
constexpr std::int64_t kRotationsBeforeRefresh = 1'000'000;

using text::num;

std::string idx(Eigen::Index i) { return std::to_string(i); }

std::size_t at(Eigen::Index i) { return static_cast<std::size_t>(i); }

// A limit widened by the relative tolerance; infinite limits stay infinite.
double widen_low(double lo, double tol) { return lo - tol * (1.0 + std::abs(lo)); }
double widen_high(double hi, double tol) { return hi + tol * (1.0 + std::abs(hi)); }

// Givens rotation (c, s) with c a + s b = h, -s a + c b = 0. hypot avoids under/overflow.
void givens(double a, double b, double& c, double& s, double& h) noexcept {
  h = std::hypot(a, b);
  c = a / h;
  s = b / h;
}

void check_finite(const Eigen::Ref<const Eigen::MatrixXd>& M, const char* name) {
  for (Eigen::Index j = 0; j < M.cols(); ++j) {
    for (Eigen::Index i = 0; i < M.rows(); ++i) {
      if (!std::isfinite(M(i, j))) {
        throw std::invalid_argument(std::string("QP: ") + name + "(" + idx(i) + ", " + idx(j) +
                                    ") = " + num(M(i, j)) + " is not finite");
      }
    }
  }
}

}  // namespace

std::string_view to_string(QpStatus s) noexcept {
  switch (s) {
    case QpStatus::kSolved:
      return "solved";
    case QpStatus::kIterationLimit:
      return "iteration_limit";
    case QpStatus::kInfeasible:
      return "infeasible";
  }
  return "unknown";
}

QpSolver::QpSolver(const Eigen::Ref<const Eigen::MatrixXd>& H,
                   const Eigen::Ref<const Eigen::MatrixXd>& A, QpSettings settings)
    : n_(H.rows()), m_(A.rows()), settings_(settings) {
  if (H.rows() != H.cols() || H.rows() < 1) {
    throw std::invalid_argument("QP: Hessian must be square with n >= 1, got " + idx(H.rows()) +
                                " x " + idx(H.cols()));
  }
  if (A.cols() != n_) {
    throw std::invalid_argument("QP: constraint matrix has " + idx(A.cols()) + " columns for " +
                                idx(n_) + " variables");
  }
  if (settings_.max_iterations < 0) {
    throw std::invalid_argument("QP: max_iterations (" + std::to_string(settings_.max_iterations) +
                                ") must be >= 0");
  }
  if (!(settings_.tolerance > 0.0 && settings_.tolerance <= kMaxTolerance)) {
    throw std::invalid_argument("QP: tolerance (" + num(settings_.tolerance) + ") must be in (0, " +
                                num(kMaxTolerance) + "]");
  }
  if (!(settings_.dependence_tolerance > 0.0 && settings_.dependence_tolerance <= kMaxTolerance)) {
    throw std::invalid_argument("QP: dependence_tolerance (" + num(settings_.dependence_tolerance) +
                                ") must be in (0, " + num(kMaxTolerance) + "]");
  }
  check_finite(H, "H");
  check_finite(A, "A");

  const double h_max = H.cwiseAbs().maxCoeff();
  double worst = 0.0;
  Eigen::Index wi = 0, wj = 0;
  for (Eigen::Index j = 0; j < n_; ++j) {
    for (Eigen::Index i = j + 1; i < n_; ++i) {
      const double e = std::abs(H(i, j) - H(j, i));
      if (e > worst) {
        worst = e;
        wi = i;
        wj = j;
      }
    }
  }
  if (worst > kSymmetryTolerance * h_max) {
    throw std::invalid_argument("QP: Hessian is not symmetric: |H(" + idx(wi) + ", " + idx(wj) +
                                ") - H(" + idx(wj) + ", " + idx(wi) + ")| = " + num(worst) + " > " +
                                num(kSymmetryTolerance) +
                                " * max|H| = " + num(kSymmetryTolerance * h_max));
  }
  H_ = 0.5 * (H + H.transpose());

  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(H_, Eigen::EigenvaluesOnly);
  lambda_min_ = eig.eigenvalues()(0);
  lambda_max_ = eig.eigenvalues()(n_ - 1);
  const double floor = static_cast<double>(n_) * kEps * lambda_max_;
  if (eig.info() != Eigen::Success || !(lambda_min_ > floor)) {
    throw std::invalid_argument("QP: Hessian is not numerically positive definite: lambda_min = " +
                                num(lambda_min_) + ", lambda_max = " + num(lambda_max_) +
                                " (lambda_min must exceed n eps lambda_max = " + num(floor) + ")");
  }
  const Eigen::LLT<Eigen::MatrixXd> llt(H_);
  if (llt.info() != Eigen::Success) {
    throw std::invalid_argument("QP: Cholesky factorisation of the Hessian failed (lambda_min = " +
                                num(lambda_min_) + ", lambda_max = " + num(lambda_max_) + ")");
  }
  Eigen::MatrixXd l_inv = Eigen::MatrixXd::Identity(n_, n_);
  llt.matrixL().solveInPlace(l_inv);
  J0_ = l_inv.transpose().triangularView<Eigen::Upper>();
  Hinv_ = J0_ * J0_.transpose();
  Hinv_ = (0.5 * (Hinv_ + Hinv_.transpose())).eval();
  h_norm_inf_ = H_.cwiseAbs().rowwise().sum().maxCoeff();
  dependence_threshold_ = settings_.dependence_tolerance / std::sqrt(lambda_min_);

  A_.resize(m_, n_);
  row_inv_norm_.resize(m_);
  for (Eigen::Index i = 0; i < m_; ++i) {
    const double norm = A.row(i).norm();
    if (!(norm > 0.0) || !std::isfinite(1.0 / norm)) {
      throw std::invalid_argument("QP: row " + idx(i) + " of A has norm " + num(norm) +
                                  " (a constraint row must be non-zero)");
    }
    A_.row(i) = A.row(i) / norm;
    row_inv_norm_(i) = 1.0 / norm;
  }

  const Eigen::Index nc = n_ + m_;
  J_ = J0_;
  R_ = Eigen::MatrixXd::Zero(n_, n_);
  active_.assign(at(n_), Active{});
  active_public_.assign(at(n_), QpConstraint{});
  state_ = Eigen::Array<std::int8_t, Eigen::Dynamic, 1>::Zero(nc);
  equality_ = Eigen::Array<std::int8_t, Eigen::Dynamic, 1>::Zero(nc);
  lo_ = Eigen::VectorXd::Zero(nc);
  hi_ = Eigen::VectorXd::Zero(nc);
  lo_tol_ = Eigen::VectorXd::Zero(nc);
  hi_tol_ = Eigen::VectorXd::Zero(nc);
  u_ = Eigen::VectorXd::Zero(n_);
  x_ = Eigen::VectorXd::Zero(n_);
  x0_ = Eigen::VectorXd::Zero(n_);
  d_ = Eigen::VectorXd::Zero(n_);
  z_ = Eigen::VectorXd::Zero(n_);
  r_ = Eigen::VectorXd::Zero(n_);
  w_ = Eigen::VectorXd::Zero(n_);
  lambda_b_ = Eigen::VectorXd::Zero(n_);
  lambda_r_ = Eigen::VectorXd::Zero(m_);
}

void QpSolver::unconstrained(const Eigen::Ref<const Eigen::VectorXd>& g,
                             Eigen::Ref<Eigen::VectorXd> x) const noexcept {
  eigen_assert(g.size() == n_ && x.size() == n_);
  // H^-1 is symmetric: its columns are its rows, and columns are contiguous.
  for (Eigen::Index i = 0; i < n_; ++i) x(i) = -Hinv_.col(i).dot(g);
}

bool QpSolver::satisfies(const Eigen::Ref<const Eigen::VectorXd>& x,
                         const Eigen::Ref<const Eigen::VectorXd>& lb,
                         const Eigen::Ref<const Eigen::VectorXd>& ub,
                         const Eigen::Ref<const Eigen::VectorXd>& l,
                         const Eigen::Ref<const Eigen::VectorXd>& u) const noexcept {
  eigen_assert(x.size() == n_ && lb.size() == n_ && ub.size() == n_);
  eigen_assert(l.size() == m_ && u.size() == m_);
  const double tol = settings_.tolerance;
  // Written as "inside" tests so that a NaN anywhere fails them.
  for (Eigen::Index k = 0; k < n_; ++k) {
    const double v = x(k);
    if (!(v >= widen_low(lb(k), tol) && v <= widen_high(ub(k), tol))) return false;
  }
  for (Eigen::Index i = 0; i < m_; ++i) {
    const double v = A_.row(i).dot(x);
    const double s = row_inv_norm_(i);
    if (!(v >= widen_low(l(i) * s, tol) && v <= widen_high(u(i) * s, tol))) return false;
  }
  return true;
}

double QpSolver::normal_dot(Eigen::Index id, const Eigen::VectorXd& v) const noexcept {
  return id < n_ ? v(id) : A_.row(id - n_).dot(v);
}

double QpSolver::target(const Active& a) const noexcept {
  return a.sign > 0.0 ? lo_(a.id) : -hi_(a.id);
}

QpSolver::LimitCheck QpSolver::load_limits(const Eigen::Ref<const Eigen::VectorXd>& lb,
                                           const Eigen::Ref<const Eigen::VectorXd>& ub,
                                           const Eigen::Ref<const Eigen::VectorXd>& l,
                                           const Eigen::Ref<const Eigen::VectorXd>& u,
                                           Eigen::Index& bad) noexcept {
  const double tol = settings_.tolerance;
  LimitCheck result = LimitCheck::kOk;
  for (Eigen::Index id = 0; id < n_ + m_; ++id) {
    double lo = 0.0, hi = 0.0;
    if (id < n_) {
      lo = lb(id);
      hi = ub(id);
    } else {
      const double s = row_inv_norm_(id - n_);
      lo = l(id - n_) * s;
      hi = u(id - n_) * s;
    }
    if (std::isnan(lo) || std::isnan(hi)) {
      bad = id;
      return LimitCheck::kNaN;
    }
    const double scale = 1.0 + std::max(std::abs(lo), std::abs(hi));
    if (result == LimitCheck::kOk && (lo == kInf || hi == -kInf || lo - hi > tol * scale)) {
      // Keep scanning: a NaN elsewhere must still be reported as such.
      result = LimitCheck::kContradictory;
      bad = id;
    }
    lo_(id) = lo;
    hi_(id) = hi;
    lo_tol_(id) = widen_low(lo, tol);
    hi_tol_(id) = widen_high(hi, tol);
    // Finite limits only: with an infinite side, scale is infinite too and the test is void.
    equality_(id) = (std::isfinite(lo) && std::isfinite(hi) && hi - lo <= tol * scale) ? 1 : 0;
  }
  return result;
}

void QpSolver::reset() noexcept { q_ = 0; }

void QpSolver::cold_start() noexcept {
  J_ = J0_;
  q_ = 0;
  rotations_ = 0;
  x_ = x0_;
  state_.setZero();
}

bool QpSolver::try_warm_start(const Eigen::Ref<const Eigen::VectorXd>& g) noexcept {
  const double tol = settings_.tolerance;
  // Primal side: every remembered limit must still exist.
  for (Eigen::Index j = 0; j < q_; ++j) {
    Active& a = active_[at(j)];
    a.equality = equality_(a.id) != 0;
    const double b = target(a);
    if (!std::isfinite(b)) return false;
    w_(j) = b - a.sign * normal_dot(a.id, x0_);
  }
  // Minimiser on the active set: x = x0 + J1 y with R' y = b - N' x0 (the active constraints
  // hold), multipliers from J1 y = H^-1 N u = J1 R u, i.e. u = R^-1 y.
  for (Eigen::Index j = 0; j < q_; ++j) {
    r_(j) = (w_(j) - R_.col(j).head(j).dot(r_.head(j))) / R_(j, j);
  }
  x_ = x0_;
  for (Eigen::Index j = 0; j < q_; ++j) x_ += r_(j) * J_.col(j);
  u_.head(q_) = r_.head(q_);
  for (Eigen::Index j = q_ - 1; j >= 0; --j) {
    u_(j) /= R_(j, j);
    u_.head(j) -= u_(j) * R_.col(j).head(j);
  }
  // Dual side: inequality multipliers must be >= 0, up to rounding on the scale of the gradient.
  const double dual_scale =
      g.lpNorm<Eigen::Infinity>() + h_norm_inf_ * x_.lpNorm<Eigen::Infinity>();
  for (Eigen::Index j = 0; j < q_; ++j) {
    const Active& a = active_[at(j)];
    if (a.equality) continue;
    if (u_(j) < -tol * dual_scale) return false;
    u_(j) = std::max(u_(j), 0.0);
  }
  // Consistency of the kept factors: the point must reproduce its own constraints.
  for (Eigen::Index j = 0; j < q_; ++j) {
    const Active& a = active_[at(j)];
    const double b = target(a);
    if (std::abs(a.sign * normal_dot(a.id, x_) - b) > tol * (1.0 + std::abs(b))) return false;
  }
  state_.setZero();
  for (Eigen::Index j = 0; j < q_; ++j) {
    const Active& a = active_[at(j)];
    state_(a.id) = a.sign > 0.0 ? std::int8_t{1} : std::int8_t{-1};
  }
  return true;
}

double QpSolver::compute_step(const Active& p) noexcept {
  if (p.id < n_) {
    for (Eigen::Index j = 0; j < n_; ++j) d_(j) = p.sign * J_(p.id, j);
  } else {
    const auto row = A_.row(p.id - n_);
    for (Eigen::Index j = 0; j < n_; ++j) d_(j) = p.sign * J_.col(j).dot(row.transpose());
  }
  z_.setZero();
  double d2sq = 0.0;
  for (Eigen::Index j = q_; j < n_; ++j) {
    z_ += d_(j) * J_.col(j);
    d2sq += d_(j) * d_(j);
  }
  r_.head(q_) = d_.head(q_);
  for (Eigen::Index j = q_ - 1; j >= 0; --j) {
    r_(j) /= R_(j, j);
    r_.head(j) -= r_(j) * R_.col(j).head(j);
  }
  return d2sq;
}

void QpSolver::rotate_columns(Eigen::Index a, Eigen::Index b, double c, double s) noexcept {
  double* ja = J_.col(a).data();
  double* jb = J_.col(b).data();
  for (Eigen::Index i = 0; i < n_; ++i) {
    const double va = ja[i];
    const double vb = jb[i];
    ja[i] = c * va + s * vb;
    jb[i] = -s * va + c * vb;
  }
  ++rotations_;
}

void QpSolver::add_constraint(const Active& p, double u_p) noexcept {
  // Fold d2 = d(q..n-1) into d(q), bottom up, rotating the same columns of J so J' n_p = d holds.
  for (Eigen::Index j = n_ - 1; j > q_; --j) {
    if (d_(j) == 0.0) continue;
    double c = 0.0, s = 0.0, h = 0.0;
    givens(d_(j - 1), d_(j), c, s, h);
    d_(j - 1) = h;
    d_(j) = 0.0;
    rotate_columns(j - 1, j, c, s);
  }
  R_.col(q_).head(q_ + 1) = d_.head(q_ + 1);
  active_[at(q_)] = p;
  u_(q_) = u_p;
  state_(p.id) = p.sign > 0.0 ? std::int8_t{1} : std::int8_t{-1};
  ++q_;
}

void QpSolver::drop_constraint(Eigen::Index k) noexcept {
  state_(active_[at(k)].id) = 0;
  // Delete column k of R; columns k+1.. shift left and R becomes upper Hessenberg from k on.
  for (Eigen::Index col = k; col + 1 < q_; ++col) {
    R_.col(col).head(col + 2) = R_.col(col + 1).head(col + 2);
    active_[at(col)] = active_[at(col + 1)];
    u_(col) = u_(col + 1);
  }
  // Restore the triangle with rotations on rows (j, j+1), mirrored on columns (j, j+1) of J.
  for (Eigen::Index j = k; j + 1 < q_; ++j) {
    const double b = R_(j + 1, j);
    if (b == 0.0) continue;
    double c = 0.0, s = 0.0, h = 0.0;
    givens(R_(j, j), b, c, s, h);
    R_(j, j) = h;
    R_(j + 1, j) = 0.0;
    for (Eigen::Index col = j + 1; col + 1 < q_; ++col) {
      const double ra = R_(j, col);
      const double rb = R_(j + 1, col);
      R_(j, col) = c * ra + s * rb;
      R_(j + 1, col) = -s * ra + c * rb;
    }
    rotate_columns(j, j + 1, c, s);
  }
  --q_;
}

QpConstraint QpSolver::to_public(const Active& a) const noexcept {
  QpConstraint c;
  c.is_bound = a.id < n_;
  c.index = static_cast<int>(c.is_bound ? a.id : a.id - n_);
  c.side = a.sign > 0.0 ? QpSide::kLower : QpSide::kUpper;
  return c;
}

void QpSolver::publish(const Eigen::Ref<const Eigen::VectorXd>& g, QpResult& result) noexcept {
  lambda_b_.setZero();
  lambda_r_.setZero();
  for (Eigen::Index j = 0; j < q_; ++j) {
    const Active& a = active_[at(j)];
    // H x + g = sum u_j n_j with n_j = sign a / ||a||, so the multiplier of a is -sign u_j / ||a||.
    const double lambda = -a.sign * u_(j);
    if (a.id < n_) {
      lambda_b_(a.id) = lambda;
    } else {
      lambda_r_(a.id - n_) = lambda * row_inv_norm_(a.id - n_);
    }
    active_public_[at(j)] = to_public(a);
  }
  for (Eigen::Index i = 0; i < n_; ++i) w_(i) = H_.col(i).dot(x_);
  result.objective = 0.5 * x_.dot(w_) + g.dot(x_);
}

QpResult QpSolver::solve(const Eigen::Ref<const Eigen::VectorXd>& g,
                         const Eigen::Ref<const Eigen::VectorXd>& lb,
                         const Eigen::Ref<const Eigen::VectorXd>& ub,
                         const Eigen::Ref<const Eigen::VectorXd>& l,
                         const Eigen::Ref<const Eigen::VectorXd>& u) noexcept {
  eigen_assert(g.size() == n_ && lb.size() == n_ && ub.size() == n_);
  eigen_assert(l.size() == m_ && u.size() == m_);
  QpResult result;
  Eigen::Index bad = -1;
  const LimitCheck limits = load_limits(lb, ub, l, u, bad);
  if (limits != LimitCheck::kOk || !g.allFinite()) {
    // Rejected before any step: forget the active set so no stale state is reported or reused.
    result.status = QpStatus::kInfeasible;
    if (limits == LimitCheck::kNaN || !g.allFinite()) {
      x_.setConstant(kNaN);
    } else {
      unconstrained(g, x_);
      result.blocking = to_public(Active{bad, 1.0, false});
    }
    q_ = 0;
    publish(g, result);
    return result;
  }

  unconstrained(g, x0_);
  const bool warm =
      settings_.warm_start && q_ > 0 && rotations_ < kRotationsBeforeRefresh && try_warm_start(g);
  if (!warm) cold_start();
  result.warm_started = warm;

  const int cap = settings_.max_iterations;
  const double threshold_sq = dependence_threshold_ * dependence_threshold_;
  int iterations = 0;
  for (;;) {
    // Most violated limit, measured as a distance (rows are at unit norm).
    Eigen::Index p_id = -1;
    double p_sign = 1.0;
    double worst = 0.0;
    for (Eigen::Index id = 0; id < n_ + m_; ++id) {
      if (state_(id) != 0) continue;
      const double v = normal_dot(id, x_);
      if (v < lo_tol_(id)) {
        if (lo_(id) - v > worst) {
          worst = lo_(id) - v;
          p_id = id;
          p_sign = 1.0;
        }
      } else if (v > hi_tol_(id)) {
        if (v - hi_(id) > worst) {
          worst = v - hi_(id);
          p_id = id;
          p_sign = -1.0;
        }
      }
    }
    if (p_id < 0) break;
    const Active p{p_id, p_sign, equality_(p_id) != 0};

    double u_p = 0.0;
    bool added = false;
    while (!added) {
      if (iterations >= cap) {
        result.status = QpStatus::kIterationLimit;
        result.blocking = to_public(p);
        result.iterations = iterations;
        publish(g, result);
        return result;
      }
      const double d2sq = compute_step(p);
      // Partial step: the largest dual step that keeps the active inequality multipliers >= 0.
      Eigen::Index k = -1;
      double t1 = kInf;
      for (Eigen::Index j = 0; j < q_; ++j) {
        if (active_[at(j)].equality || !(r_(j) > 0.0)) continue;
        const double ratio = u_(j) / r_(j);
        if (ratio < t1) {
          t1 = ratio;
          k = j;
        }
      }
      const bool independent = d2sq > threshold_sq;
      if (!independent && k < 0) {
        // n_p is a combination of active normals whose multipliers can all grow without bound:
        // the dual is unbounded, no point meets the active limits and p together.
        result.status = QpStatus::kInfeasible;
        result.blocking = to_public(p);
        result.iterations = iterations;
        publish(g, result);
        return result;
      }
      bool full = false;
      double t = t1;
      if (independent) {
        const double s = p.sign * normal_dot(p.id, x_) - target(p);
        const double t2 = std::max(-s / d2sq, 0.0);
        full = t2 <= t1;
        if (full) t = t2;
        x_ += t * z_;
      }
      for (Eigen::Index j = 0; j < q_; ++j) {
        u_(j) -= t * r_(j);
        if (!active_[at(j)].equality && u_(j) < 0.0) u_(j) = 0.0;
      }
      u_p += t;
      ++iterations;
      if (full) {
        add_constraint(p, u_p);
        added = true;
      } else {
        drop_constraint(k);
      }
    }
  }
  result.status = QpStatus::kSolved;
  result.iterations = iterations;
  publish(g, result);
  return result;
}

}  // namespace flexctl::mpc
