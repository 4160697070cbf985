// Dual active-set QP solver against the KKT conditions, against a brute-force enumeration of
// active sets, warm start against cold start, the iteration cap, infeasibility and the
// allocation contract.

#include "flexctl/mpc/qp.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "support/alloc_counter.hpp"

namespace flexctl::mpc {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kEps = std::numeric_limits<double>::epsilon();

// ---------------------------------------------------------------------------------------------
// Random problems

enum class Kind {
  kGeneral,           // random bounds and rows around a feasible point
  kDuplicate,         // plus exact copies of rows (same or different limits)
  kParallel,          // plus rows c * a_i, c of either sign
  kEquality,          // plus rows and bounds with l == u
  kVertex,            // more than n limits tight at a known optimum, some multipliers zero
  kCrossed,           // infeasible: one row with l > u
  kDisjointParallel,  // infeasible: a' x >= b + margin and c a' x <= c b
  kBoxRow,            // infeasible: a finite box and a row beyond its corner
};

bool is_infeasible(Kind k) {
  return k == Kind::kCrossed || k == Kind::kDisjointParallel || k == Kind::kBoxRow;
}

struct Problem {
  Kind kind = Kind::kGeneral;
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
  Eigen::MatrixXd A;  // m x n
  Eigen::VectorXd lb, ub, l, u;
  bool has_known_solution = false;
  Eigen::VectorXd x_known;
};

double uniform(std::mt19937& rng, double a, double b) {
  return std::uniform_real_distribution<double>(a, b)(rng);
}
int uniform_int(std::mt19937& rng, int a, int b) {
  return std::uniform_int_distribution<int>(a, b)(rng);
}
Eigen::VectorXd gaussian(std::mt19937& rng, Eigen::Index n, double sigma = 1.0) {
  std::normal_distribution<double> d(0.0, sigma);
  Eigen::VectorXd v(n);
  for (Eigen::Index i = 0; i < n; ++i) v(i) = d(rng);
  return v;
}

/// Q diag(lambda) Q' with Q Haar-like orthogonal and lambda log-spaced from scale to scale/cond.
Eigen::MatrixXd random_spd(std::mt19937& rng, Eigen::Index n, double cond, double scale) {
  Eigen::MatrixXd G(n, n);
  for (Eigen::Index j = 0; j < n; ++j) G.col(j) = gaussian(rng, n);
  const Eigen::MatrixXd Q = Eigen::HouseholderQR<Eigen::MatrixXd>(G).householderQ();
  Eigen::VectorXd lambda(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double f = n == 1 ? 0.0 : static_cast<double>(i) / static_cast<double>(n - 1);
    lambda(i) = scale * std::pow(cond, -f);
  }
  Eigen::MatrixXd H = Q * lambda.asDiagonal() * Q.transpose();
  return 0.5 * (H + H.transpose());
}

void append_row(Problem& p, const Eigen::VectorXd& a, double lo, double hi) {
  const Eigen::Index m = p.A.rows();
  p.A.conservativeResize(m + 1, Eigen::NoChange);
  p.A.row(m) = a.transpose();
  p.l.conservativeResize(m + 1);
  p.u.conservativeResize(m + 1);
  p.l(m) = lo;
  p.u(m) = hi;
}

/// Limits [v - w1, v + w2] around v with one side dropped at random.
void random_interval(std::mt19937& rng, double v, double scale, double& lo, double& hi) {
  lo = v - uniform(rng, 0.05, 1.5) * scale;
  hi = v + uniform(rng, 0.05, 1.5) * scale;
  const double r = uniform(rng, 0.0, 1.0);
  if (r < 0.15) lo = -kInf;
  if (r > 0.85) hi = kInf;
}

Problem random_problem(std::mt19937& rng, Kind kind, Eigen::Index n, bool small) {
  Problem p;
  p.kind = kind;
  const double cond = std::pow(10.0, uniform(rng, 0.0, 6.0));
  const double scale = std::pow(10.0, uniform(rng, -1.0, 2.0));
  p.H = random_spd(rng, n, cond, scale);
  const Eigen::VectorXd x_f = gaussian(rng, n);         // feasible by construction
  const Eigen::VectorXd x_unc = gaussian(rng, n, 3.0);  // unconstrained minimiser, often outside
  p.g = -p.H * x_unc;
  p.A.resize(0, n);
  p.lb = Eigen::VectorXd::Constant(n, -kInf);
  p.ub = Eigen::VectorXd::Constant(n, kInf);

  if (kind == Kind::kVertex) {
    // x_f is the optimum: rows tight at their lower limit, more of them than n, and a gradient
    // that is a non-negative combination of some of their normals (others weakly active).
    Eigen::VectorXd grad = Eigen::VectorXd::Zero(n);
    const int m = static_cast<int>(n) + uniform_int(rng, 1, 3);
    for (int i = 0; i < m; ++i) {
      const Eigen::VectorXd a = gaussian(rng, n);
      const double v = a.dot(x_f);
      append_row(p, a, v, uniform(rng, 0.0, 1.0) < 0.5 ? kInf : v + uniform(rng, 0.1, 2.0));
      if (uniform(rng, 0.0, 1.0) < 0.6) grad += uniform(rng, 0.0, 2.0) * scale * a;
    }
    for (Eigen::Index k = 0; k < n; ++k) {
      if (uniform(rng, 0.0, 1.0) < 0.3) {
        p.ub(k) = x_f(k);  // tight upper bound, with or without a multiplier
        if (uniform(rng, 0.0, 1.0) < 0.5) grad(k) -= uniform(rng, 0.0, 2.0) * scale;
      }
    }
    // H x + g = grad = -(bound multipliers + A' row multipliers) with the right signs.
    p.g = grad - p.H * x_f;
    p.has_known_solution = true;
    p.x_known = x_f;
    return p;
  }

  for (Eigen::Index k = 0; k < n; ++k) {
    const double r = uniform(rng, 0.0, 1.0);
    if (r < 0.5) {
      p.lb(k) = x_f(k) - uniform(rng, 0.05, 1.5);
      p.ub(k) = x_f(k) + uniform(rng, 0.05, 1.5);
    } else if (r < 0.65) {
      p.lb(k) = x_f(k) - uniform(rng, 0.05, 1.5);
    } else if (r < 0.8) {
      p.ub(k) = x_f(k) + uniform(rng, 0.05, 1.5);
    }
  }
  const int m = small ? uniform_int(rng, 0, static_cast<int>(n) + 1)
                      : uniform_int(rng, 0, 2 * static_cast<int>(n));
  for (int i = 0; i < m; ++i) {
    const Eigen::VectorXd a = gaussian(rng, n);
    double lo = 0.0, hi = 0.0;
    random_interval(rng, a.dot(x_f), a.norm(), lo, hi);
    append_row(p, a, lo, hi);
  }
  auto some_row = [&]() -> Eigen::Index {
    if (p.A.rows() == 0) {
      const Eigen::VectorXd a = gaussian(rng, n);
      double lo = 0.0, hi = 0.0;
      random_interval(rng, a.dot(x_f), a.norm(), lo, hi);
      append_row(p, a, lo, hi);
    }
    return uniform_int(rng, 0, static_cast<int>(p.A.rows()) - 1);
  };

  switch (kind) {
    case Kind::kDuplicate:
      for (int c = uniform_int(rng, 1, 2); c > 0; --c) {
        const Eigen::Index i = some_row();
        const Eigen::VectorXd a = p.A.row(i).transpose();
        if (uniform(rng, 0.0, 1.0) < 0.5) {
          append_row(p, a, p.l(i), p.u(i));
        } else {
          double lo = 0.0, hi = 0.0;
          random_interval(rng, a.dot(x_f), a.norm(), lo, hi);
          append_row(p, a, lo, hi);
        }
      }
      break;
    case Kind::kParallel:
      for (int c = uniform_int(rng, 1, 2); c > 0; --c) {
        const Eigen::Index i = some_row();
        const double f =
            (uniform(rng, 0.0, 1.0) < 0.5 ? -1.0 : 1.0) * std::pow(10.0, uniform(rng, -1.0, 1.0));
        const Eigen::VectorXd a = f * p.A.row(i).transpose();
        if (uniform(rng, 0.0, 1.0) < 0.5) {
          // The same half-spaces, scaled: coincident limits.
          append_row(p, a, f > 0 ? f * p.l(i) : f * p.u(i), f > 0 ? f * p.u(i) : f * p.l(i));
        } else {
          double lo = 0.0, hi = 0.0;
          random_interval(rng, a.dot(x_f), a.norm(), lo, hi);
          append_row(p, a, lo, hi);
        }
      }
      break;
    case Kind::kEquality: {
      const int count = uniform_int(rng, 1, static_cast<int>(std::min<Eigen::Index>(n, 3)));
      for (int c = 0; c < count; ++c) {
        if (uniform(rng, 0.0, 1.0) < 0.3) {
          const auto k = static_cast<Eigen::Index>(uniform_int(rng, 0, static_cast<int>(n) - 1));
          p.lb(k) = p.ub(k) = x_f(k);
        } else {
          const Eigen::Index i = some_row();
          p.l(i) = p.u(i) = p.A.row(i).dot(x_f);
          if (uniform(rng, 0.0, 1.0) < 0.3) {
            append_row(p, 2.0 * p.A.row(i).transpose(), 2.0 * p.l(i), 2.0 * p.u(i));
          }
        }
      }
      break;
    }
    case Kind::kCrossed: {
      const Eigen::VectorXd a = gaussian(rng, n);
      const double v = a.dot(x_f);
      const double margin = uniform(rng, 0.1, 1.0) * a.norm();
      append_row(p, a, v + margin, v - margin);
      break;
    }
    case Kind::kDisjointParallel: {
      const Eigen::VectorXd a = gaussian(rng, n);
      const double v = a.dot(x_f);
      const double c = std::pow(10.0, uniform(rng, -1.0, 1.0));
      append_row(p, a, v + uniform(rng, 0.1, 1.0) * a.norm(), kInf);
      append_row(p, c * a, -kInf, c * v);
      break;
    }
    case Kind::kBoxRow: {
      const Eigen::VectorXd w = Eigen::VectorXd::Constant(n, uniform(rng, 0.2, 1.0));
      p.lb = x_f - w;
      p.ub = x_f + w;
      const Eigen::VectorXd ones = Eigen::VectorXd::Ones(n);
      const double margin = uniform(rng, 0.1, 1.0) * std::sqrt(static_cast<double>(n));
      append_row(p, ones, x_f.sum() + w.sum() + margin, kInf);
      break;
    }
    case Kind::kGeneral:
    case Kind::kVertex:
      break;
  }
  return p;
}

double condition(const Eigen::MatrixXd& H) {
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> e(H, Eigen::EigenvaluesOnly);
  return e.eigenvalues()(H.rows() - 1) / e.eigenvalues()(0);
}

// ---------------------------------------------------------------------------------------------
// KKT conditions in the caller's units

struct Kkt {
  double stationarity = 0.0;     // ||H x + g + lambda_b + A' lambda_r||_inf / gradient scale
  double primal = 0.0;           // worst violation, unit rows, relative to 1 + |limit|
  double sign = 0.0;             // worst wrong-signed multiplier / gradient scale
  double complementarity = 0.0;  // worst |multiplier| * slack, both relative
};

Kkt check_kkt(const Problem& p, const Eigen::VectorXd& x, const Eigen::VectorXd& lb_mult,
              const Eigen::VectorXd& row_mult) {
  Kkt k;
  const Eigen::Index n = x.size();
  const Eigen::VectorXd res = p.H * x + p.g + lb_mult + p.A.transpose() * row_mult;
  // Scale: the largest term that enters any component of the gradient.
  const Eigen::VectorXd terms = (p.H.cwiseAbs() * x.cwiseAbs()) + p.g.cwiseAbs() +
                                lb_mult.cwiseAbs() +
                                p.A.transpose().cwiseAbs() * row_mult.cwiseAbs();
  const double gscale = std::max(terms.maxCoeff(), std::numeric_limits<double>::min());
  k.stationarity = res.lpNorm<Eigen::Infinity>() / gscale;

  auto one = [&](double v, double lo, double hi, double mult, double norm) {
    // Unit-row scale, as the solver measures limits.
    v /= norm;
    lo /= norm;
    hi /= norm;
    const double m = mult * norm / gscale;
    k.primal =
        std::max({k.primal, (lo - v) / (1.0 + std::abs(lo)), (v - hi) / (1.0 + std::abs(hi))});
    if (m > 0.0) {  // upper limit active
      if (!std::isfinite(hi) || lo == hi) {
        if (!std::isfinite(hi)) k.sign = std::max(k.sign, m);
      } else {
        k.complementarity = std::max(k.complementarity, m * (hi - v) / (1.0 + std::abs(hi)));
      }
    } else if (m < 0.0) {  // lower limit active
      if (!std::isfinite(lo)) {
        k.sign = std::max(k.sign, -m);
      } else if (lo != hi) {
        k.complementarity = std::max(k.complementarity, -m * (v - lo) / (1.0 + std::abs(lo)));
      }
    }
  };
  for (Eigen::Index j = 0; j < n; ++j) one(x(j), p.lb(j), p.ub(j), lb_mult(j), 1.0);
  for (Eigen::Index i = 0; i < p.A.rows(); ++i) {
    one(p.A.row(i).dot(x), p.l(i), p.u(i), row_mult(i), p.A.row(i).norm());
  }
  return k;
}

// ---------------------------------------------------------------------------------------------
// Brute force: every set of <= n limits with linearly independent normals, each solved as an
// equality-constrained QP by a dense KKT solve (no shared code with the solver); the best
// feasible one is the optimum.

struct Limit {
  Eigen::VectorXd a;
  double b;
};

std::vector<std::vector<Limit>> limit_choices(const Problem& p) {
  // For each constraint the limits it can hold at (one for an equality).
  std::vector<std::vector<Limit>> c;
  const Eigen::Index n = p.H.rows();
  auto add = [&](const Eigen::VectorXd& a, double lo, double hi) {
    std::vector<Limit> s;
    if (std::isfinite(lo)) s.push_back({a, lo});
    if (std::isfinite(hi) && hi != lo) s.push_back({a, hi});
    if (!s.empty()) c.push_back(s);
  };
  for (Eigen::Index k = 0; k < n; ++k) add(Eigen::VectorXd::Unit(n, k), p.lb(k), p.ub(k));
  for (Eigen::Index i = 0; i < p.A.rows(); ++i) add(p.A.row(i).transpose(), p.l(i), p.u(i));
  return c;
}

bool feasible(const Problem& p, const Eigen::VectorXd& x, double tol) {
  auto ok = [&](double v, double lo, double hi, double norm) {
    v /= norm;
    lo /= norm;
    hi /= norm;
    return v >= lo - tol * (1.0 + std::abs(lo)) && v <= hi + tol * (1.0 + std::abs(hi));
  };
  for (Eigen::Index k = 0; k < x.size(); ++k) {
    if (!ok(x(k), p.lb(k), p.ub(k), 1.0)) return false;
  }
  for (Eigen::Index i = 0; i < p.A.rows(); ++i) {
    if (!ok(p.A.row(i).dot(x), p.l(i), p.u(i), p.A.row(i).norm())) return false;
  }
  return true;
}

double objective(const Problem& p, const Eigen::VectorXd& x) {
  return 0.5 * x.dot(p.H * x) + p.g.dot(x);
}

struct BruteForce {
  bool feasible = false;
  Eigen::VectorXd x;
  double f = kInf;
};

BruteForce brute_force(const Problem& p, double feas_tol) {
  const Eigen::Index n = p.H.rows();
  const auto choices = limit_choices(p);
  const auto M = static_cast<int>(choices.size());
  BruteForce best;
  std::vector<const Limit*> chosen;
  auto evaluate = [&]() {
    const auto k = static_cast<Eigen::Index>(chosen.size());
    Eigen::MatrixXd N(k, n);
    Eigen::VectorXd b(k);
    for (Eigen::Index i = 0; i < k; ++i) {
      N.row(i) = chosen[static_cast<std::size_t>(i)]->a.transpose();
      b(i) = chosen[static_cast<std::size_t>(i)]->b;
    }
    if (k > 0 && Eigen::ColPivHouseholderQR<Eigen::MatrixXd>(N).rank() < k) return;
    Eigen::MatrixXd K = Eigen::MatrixXd::Zero(n + k, n + k);
    K.topLeftCorner(n, n) = p.H;
    K.topRightCorner(n, k) = N.transpose();
    K.bottomLeftCorner(k, n) = N;
    Eigen::VectorXd rhs(n + k);
    rhs << -p.g, b;
    const Eigen::VectorXd sol = Eigen::PartialPivLU<Eigen::MatrixXd>(K).solve(rhs);
    const Eigen::VectorXd x = sol.head(n);
    if (!feasible(p, x, feas_tol)) return;
    const double f = objective(p, x);
    if (f < best.f) {
      best.f = f;
      best.x = x;
      best.feasible = true;
    }
  };
  // Depth-first over constraints: skip, or take one of its limits; at most n taken.
  auto recurse = [&](auto&& self, int next) -> void {
    if (next == M) {
      evaluate();
      return;
    }
    self(self, next + 1);
    if (static_cast<Eigen::Index>(chosen.size()) == n) return;
    for (const Limit& lim : choices[static_cast<std::size_t>(next)]) {
      chosen.push_back(&lim);
      self(self, next + 1);
      chosen.pop_back();
    }
  };
  recurse(recurse, 0);
  return best;
}

// ---------------------------------------------------------------------------------------------
// Tolerances

// The random problems reach cond(H) = 1e6. Rounding in an orthogonal-factor QP method gives
// relative errors of about n eps cond(H) in x and in the multipliers; the stationarity residual
// is measured relative to the largest gradient term. Allow 100x that bound: n <= 12,
// 100 * 12 * 2.2e-16 * cond = 2.7e-13 * cond (2.7e-7 at cond 1e6).
double kkt_tolerance(Eigen::Index n, double cond) {
  return 100.0 * static_cast<double>(n) * kEps * std::max(cond, 1.0);
}
// Primal feasibility: the solver accepts violations up to its tolerance (1e-9 relative); the
// limits it made active hold to rounding. 2x the solver tolerance.
constexpr double kPrimalTol = 2e-9;
// Brute-force agreement, the brief's "~1e-8 relative" in the objective and in x.
constexpr double kBruteObjectiveTol = 1e-8;
constexpr double kBruteXTol = 1e-8;
// The brute force counts a point as feasible with the solver's own tolerance.
constexpr double kBruteFeasTol = 1e-9;
// Brute force is exponential: 2^M subsets of limits; keep it to n <= 4 and M <= 7 constraints.
constexpr Eigen::Index kBruteMaxN = 4;
constexpr std::size_t kBruteMaxConstraints = 7;

QpSettings test_settings() {
  QpSettings s;
  s.max_iterations = 500;  // large enough that every random problem ends by itself
  return s;
}

// ---------------------------------------------------------------------------------------------

TEST(QpStatus, Names) {
  EXPECT_EQ(to_string(QpStatus::kSolved), "solved");
  EXPECT_EQ(to_string(QpStatus::kIterationLimit), "iteration_limit");
  EXPECT_EQ(to_string(QpStatus::kInfeasible), "infeasible");
}

template <typename F>
std::string message_of(F&& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "<no exception>";
}

TEST(QpSolverSetup, RejectsBadDataWithTheNumbers) {
  const Eigen::MatrixXd I2 = Eigen::MatrixXd::Identity(2, 2);
  const Eigen::MatrixXd none(0, 2);
  EXPECT_NE(message_of([&] { QpSolver(Eigen::MatrixXd::Identity(2, 3), none); }).find("2 x 3"),
            std::string::npos);
  EXPECT_NE(message_of([&] {
              QpSolver(I2, Eigen::MatrixXd::Ones(1, 3));
            }).find("3 columns for 2 variables"),
            std::string::npos);
  Eigen::MatrixXd asym = I2;
  asym(1, 0) = 0.5;
  EXPECT_NE(message_of([&] { QpSolver(asym, none); }).find("H(1, 0)"), std::string::npos);
  Eigen::MatrixXd indef = I2;
  indef(1, 1) = -1.0;
  EXPECT_NE(message_of([&] { QpSolver(indef, none); }).find("lambda_min = -1"), std::string::npos);
  Eigen::MatrixXd singular = Eigen::MatrixXd::Ones(2, 2);
  EXPECT_NE(message_of([&] { QpSolver(singular, none); }).find("positive definite"),
            std::string::npos);
  Eigen::MatrixXd nan = I2;
  nan(0, 1) = nan(1, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(message_of([&] { QpSolver(nan, none); }).find("H(1, 0) = nan"), std::string::npos);
  Eigen::MatrixXd rows = Eigen::MatrixXd::Ones(3, 2);
  rows.row(2).setZero();
  EXPECT_NE(message_of([&] { QpSolver(I2, rows); }).find("row 2 of A has norm 0"),
            std::string::npos);
  QpSettings s;
  s.max_iterations = -1;
  EXPECT_NE(message_of([&] { QpSolver(I2, none, s); }).find("max_iterations (-1)"),
            std::string::npos);
  s = QpSettings{};
  s.tolerance = 0.0;
  EXPECT_NE(message_of([&] { QpSolver(I2, none, s); }).find("tolerance (0)"), std::string::npos);
  s = QpSettings{};
  s.dependence_tolerance = 0.1;
  EXPECT_NE(message_of([&] { QpSolver(I2, none, s); }).find("dependence_tolerance (0.1)"),
            std::string::npos);
}

TEST(QpSolverSetup, ReportsTheHessianCondition) {
  Eigen::MatrixXd H = Eigen::MatrixXd::Identity(3, 3);
  H(2, 2) = 1e-4;
  const QpSolver qp(H, Eigen::MatrixXd(0, 3));
  EXPECT_NEAR(qp.hessian_condition(), 1e4, 1e4 * 1e-12);
}

// A 2-D problem solved by hand: min 0.5 |x|^2 - (2, 2)' x, x1 + x2 <= 1, x1 >= 0.75.
// Unconstrained (2, 2); on x1 + x2 = 1 the minimiser is (0.5, 0.5), which violates x1 >= 0.75,
// so both hold: x = (0.75, 0.25); H x + g = (-1.25, -1.75) = -lambda_b e1 - lambda_r (1, 1)
// gives lambda_r = 1.75 (upper side, >= 0), lambda_b = -0.5 (lower side, <= 0).
TEST(QpSolver, SolvesAHandCheckedProblem) {
  const Eigen::MatrixXd H = Eigen::MatrixXd::Identity(2, 2);
  const Eigen::MatrixXd A = Eigen::MatrixXd::Ones(1, 2);
  QpSolver qp(H, A);
  const Eigen::Vector2d g(-2.0, -2.0), lb(0.75, -kInf), ub(kInf, kInf);
  const Eigen::VectorXd l = Eigen::VectorXd::Constant(1, -kInf), u = Eigen::VectorXd::Ones(1);
  const QpResult r = qp.solve(g, lb, ub, l, u);
  ASSERT_EQ(r.status, QpStatus::kSolved);
  EXPECT_NEAR(qp.x()(0), 0.75, 1e-15);
  EXPECT_NEAR(qp.x()(1), 0.25, 1e-15);
  EXPECT_NEAR(qp.row_multipliers()(0), 1.75, 1e-15);
  EXPECT_NEAR(qp.bound_multipliers()(0), -0.5, 1e-15);
  EXPECT_EQ(qp.bound_multipliers()(1), 0.0);
  EXPECT_NEAR(r.objective, 0.5 * (0.75 * 0.75 + 0.25 * 0.25) - 2.0, 1e-15);
  ASSERT_EQ(qp.active_set().size(), 2U);
  const QpConstraint row{false, 0, QpSide::kUpper};
  const QpConstraint bound{true, 0, QpSide::kLower};
  EXPECT_TRUE((qp.active_set()[0] == row && qp.active_set()[1] == bound) ||
              (qp.active_set()[0] == bound && qp.active_set()[1] == row));
  EXPECT_TRUE(qp.satisfies(qp.x(), lb, ub, l, u));
}

TEST(QpSolver, UnconstrainedMinimiserIsUsedWhenItSatisfiesEveryLimit) {
  std::mt19937 rng{42};
  const Eigen::MatrixXd H = random_spd(rng, 5, 1e3, 2.0);
  const Eigen::MatrixXd A = Eigen::MatrixXd::Random(4, 5);
  QpSolver qp(H, A);
  const Eigen::VectorXd g = gaussian(rng, 5);
  Eigen::VectorXd x(5);
  qp.unconstrained(g, x);
  const Eigen::VectorXd direct = -H.ldlt().solve(g);
  // Both are backward stable solves of H x = -g: agreement to cond(H) eps.
  EXPECT_LE((x - direct).lpNorm<Eigen::Infinity>(), 1e3 * 10.0 * kEps * direct.norm());
  const Eigen::VectorXd ax = A * x;
  const Eigen::VectorXd lb = x.array() - 1.0, ub = x.array() + 1.0;
  const Eigen::VectorXd l = ax.array() - 0.5, u = ax.array() + 0.5;
  ASSERT_TRUE(qp.satisfies(x, lb, ub, l, u));
  const QpResult r = qp.solve(g, lb, ub, l, u);
  EXPECT_EQ(r.status, QpStatus::kSolved);
  EXPECT_EQ(r.iterations, 0);
  EXPECT_TRUE(qp.active_set().empty());
  EXPECT_EQ(qp.x(), x);
  // A limit just inside the tolerance still satisfies; one clearly beyond does not.
  Eigen::VectorXd u_tight = u;
  u_tight(0) = ax(0) - 0.5e-9;
  EXPECT_TRUE(qp.satisfies(x, lb, ub, l, u_tight));
  u_tight(0) = ax(0) - 1e-6;
  EXPECT_FALSE(qp.satisfies(x, lb, ub, l, u_tight));
  Eigen::VectorXd x_nan = x;
  x_nan(2) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(qp.satisfies(x_nan, lb, ub, l, u));
}

TEST(QpSolver, RowScalingDoesNotChangeTheSolution) {
  std::mt19937 rng{42};
  const Eigen::MatrixXd H = random_spd(rng, 4, 1e2, 1.0);
  const Eigen::MatrixXd A = Eigen::MatrixXd::Random(3, 4);
  const Eigen::Vector3d scale(1e-3, 1.0, 1e4);
  const Eigen::VectorXd g = gaussian(rng, 4, 5.0);
  const Eigen::VectorXd lb = Eigen::VectorXd::Constant(4, -1.0), ub = -lb;
  const Eigen::VectorXd l = Eigen::VectorXd::Constant(3, -0.3), u = -l;
  QpSolver a(H, A), b(H, scale.asDiagonal() * A);
  ASSERT_EQ(a.solve(g, lb, ub, l, u).status, QpStatus::kSolved);
  const Eigen::VectorXd ls = scale.cwiseProduct(l), us = scale.cwiseProduct(u);
  ASSERT_EQ(b.solve(g, lb, ub, ls, us).status, QpStatus::kSolved);
  EXPECT_LE((a.x() - b.x()).lpNorm<Eigen::Infinity>(), 1e-12);
  ASSERT_FALSE(a.active_set().empty());
  // Multipliers scale inversely with the rows (A' lambda is invariant).
  EXPECT_LE(
      (a.row_multipliers() - scale.cwiseProduct(b.row_multipliers())).lpNorm<Eigen::Infinity>(),
      1e-10 * (1.0 + a.row_multipliers().lpNorm<Eigen::Infinity>()));
}

// Seeded random problems of every kind: KKT conditions for all, the known optimum for the
// vertex problems, the brute-force optimum for the small ones, kInfeasible for the infeasible.
TEST(QpSolver, RandomProblemsMeetTheKktConditionsAndTheBruteForceOptimum) {
  std::mt19937 rng{42};
  constexpr int kProblems = 5000;
  const Kind kinds[] = {Kind::kGeneral,  Kind::kGeneral,          Kind::kGeneral, Kind::kDuplicate,
                        Kind::kParallel, Kind::kEquality,         Kind::kVertex,  Kind::kGeneral,
                        Kind::kCrossed,  Kind::kDisjointParallel, Kind::kBoxRow};
  constexpr int kKinds = sizeof(kinds) / sizeof(kinds[0]);
  Kkt worst;
  double worst_stationarity_over_tol = 0.0;
  double worst_known_x = 0.0, worst_brute_f = 0.0, worst_brute_x = 0.0;
  int solved = 0, infeasible = 0, brute_compared = 0, brute_infeasible = 0, max_iterations = 0;
  long total_iterations = 0;
  for (int trial = 0; trial < kProblems; ++trial) {
    const Kind kind = kinds[trial % kKinds];
    const bool small = trial % 2 == 0;
    const auto n =
        static_cast<Eigen::Index>(small ? uniform_int(rng, 1, 4) : uniform_int(rng, 1, 12));
    const Problem p = random_problem(rng, kind, n, small);
    SCOPED_TRACE("trial " + std::to_string(trial) + ", kind " +
                 std::to_string(static_cast<int>(kind)) + ", n " + std::to_string(n) + ", m " +
                 std::to_string(p.A.rows()));
    const double cond = condition(p.H);
    QpSolver qp(p.H, p.A, test_settings());
    const QpResult r = qp.solve(p.g, p.lb, p.ub, p.l, p.u);
    max_iterations = std::max(max_iterations, r.iterations);
    total_iterations += r.iterations;

    const bool brute_eligible = n <= kBruteMaxN && limit_choices(p).size() <= kBruteMaxConstraints;
    if (is_infeasible(kind)) {
      ASSERT_EQ(r.status, QpStatus::kInfeasible);
      ++infeasible;
      EXPECT_FALSE(qp.satisfies(qp.x(), p.lb, p.ub, p.l, p.u));
      if (brute_eligible) {
        EXPECT_FALSE(brute_force(p, kBruteFeasTol).feasible);
        ++brute_infeasible;
      }
      continue;
    }
    ASSERT_EQ(r.status, QpStatus::kSolved);
    ++solved;
    const Kkt k = check_kkt(p, qp.x(), qp.bound_multipliers(), qp.row_multipliers());
    const double tol = kkt_tolerance(n, cond);
    EXPECT_LE(k.stationarity, tol);
    EXPECT_LE(k.primal, kPrimalTol);
    EXPECT_LE(k.sign, tol);
    EXPECT_LE(k.complementarity, tol);
    EXPECT_TRUE(qp.satisfies(qp.x(), p.lb, p.ub, p.l, p.u));
    EXPECT_NEAR(r.objective, objective(p, qp.x()), 1e-12 * (1.0 + std::abs(objective(p, qp.x()))));
    worst.stationarity = std::max(worst.stationarity, k.stationarity);
    worst.primal = std::max(worst.primal, k.primal);
    worst.sign = std::max(worst.sign, k.sign);
    worst.complementarity = std::max(worst.complementarity, k.complementarity);
    worst_stationarity_over_tol = std::max(worst_stationarity_over_tol, k.stationarity / tol);

    if (p.has_known_solution) {
      const double e = (qp.x() - p.x_known).lpNorm<Eigen::Infinity>() /
                       (1.0 + p.x_known.lpNorm<Eigen::Infinity>());
      // x error of a solve with cond(H): the same n eps cond bound as the multipliers.
      EXPECT_LE(e, tol);
      worst_known_x = std::max(worst_known_x, e);
    }
    if (brute_eligible) {
      const BruteForce b = brute_force(p, kBruteFeasTol);
      ASSERT_TRUE(b.feasible);
      const double f_scale = 1.0 + std::abs(b.f) + 0.5 * b.x.dot(p.H * b.x);
      const double ef = std::abs(r.objective - b.f) / f_scale;
      const double ex =
          (qp.x() - b.x).lpNorm<Eigen::Infinity>() / (1.0 + b.x.lpNorm<Eigen::Infinity>());
      EXPECT_LE(ef, kBruteObjectiveTol);
      EXPECT_LE(ex, kBruteXTol);
      worst_brute_f = std::max(worst_brute_f, ef);
      worst_brute_x = std::max(worst_brute_x, ex);
      ++brute_compared;
    }
  }
  std::printf(
      "[qp] %d solved, %d infeasible; brute force compared %d (+%d infeasible); iterations mean "
      "%.2f max %d\n[qp] worst KKT: stationarity %.2e (%.2e of its tolerance), primal %.2e, "
      "sign %.2e, complementarity %.2e; known-optimum x %.2e; brute force f %.2e x %.2e\n",
      solved, infeasible, brute_compared, brute_infeasible,
      static_cast<double>(total_iterations) / kProblems, max_iterations, worst.stationarity,
      worst_stationarity_over_tol, worst.primal, worst.sign, worst.complementarity, worst_known_x,
      worst_brute_f, worst_brute_x);
  // The sweep must really exercise each check.
  EXPECT_GT(brute_compared, 500);
  EXPECT_GT(brute_infeasible, 50);
}

// ---------------------------------------------------------------------------------------------
// A DMC-shaped QP: moves of 2 MVs over 3 samples, P = 30 for 2 CVs, first-order-lag step
// responses with cross coupling; rate limits as bounds, amplitude limits as cumulative rows,
// three output rows of the dynamic matrix.

struct DmcQp {
  Eigen::MatrixXd D;  // 60 x 6 dynamic matrix
  Eigen::MatrixXd H;  // 6 x 6: 2 (D' D + lambda I)
  Eigen::MatrixXd A;  // 9 x 6: 6 cumulative rows, 3 output rows
  Eigen::VectorXd lb, ub, l, u;
};

DmcQp dmc_qp() {
  constexpr int kP = 30, kNu = 3;
  const double gain[2][2] = {{1.0, 0.3}, {0.4, 0.8}};
  const double tau[2][2] = {{6.0, 9.0}, {4.0, 3.0}};
  DmcQp q;
  q.D = Eigen::MatrixXd::Zero(2 * kP, 2 * kNu);
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      for (int m = 0; m < kNu; ++m) {
        for (int k = m; k < kP; ++k) {
          q.D(cv * kP + k, mv * kNu + m) =
              gain[cv][mv] * (1.0 - std::exp(-static_cast<double>(k - m + 1) / tau[cv][mv]));
        }
      }
    }
  }
  q.H = 2.0 * (q.D.transpose() * q.D + 0.5 * Eigen::MatrixXd::Identity(2 * kNu, 2 * kNu));
  q.A = Eigen::MatrixXd::Zero(9, 2 * kNu);
  for (int mv = 0; mv < 2; ++mv) {
    for (int k = 0; k < kNu; ++k) {
      for (int j = 0; j <= k; ++j) q.A(mv * kNu + k, mv * kNu + j) = 1.0;
    }
  }
  q.A.row(6) = q.D.row(4);
  q.A.row(7) = q.D.row(14);
  q.A.row(8) = q.D.row(kP - 1);
  q.lb = Eigen::VectorXd::Constant(2 * kNu, -0.25);
  q.ub = -q.lb;
  q.l = Eigen::VectorXd::Constant(9, -0.6);
  q.u = -q.l;
  q.l.tail(3).setConstant(-4.0);
  q.u.tail(3).setConstant(4.0);
  return q;
}

/// g = -2 D' e for a slowly varying error profile e over the horizon (a DMC sample sequence).
Eigen::VectorXd dmc_gradient(const DmcQp& q, int t) {
  Eigen::VectorXd e(q.D.rows());
  const double tt = static_cast<double>(t);
  for (Eigen::Index k = 0; k < e.size(); ++k) {
    const double kk = static_cast<double>(k % 30);
    e(k) = (k < 30 ? 3.0 : 2.0) * std::sin(0.01 * tt + 0.05 * kk) + 0.8 * std::sin(0.031 * tt);
  }
  return -2.0 * q.D.transpose() * e;
}

TEST(QpSolverWarmStart, MatchesColdStartWithFewerIterations) {
  const DmcQp q = dmc_qp();
  QpSettings cold_settings;
  cold_settings.warm_start = false;
  QpSolver warm(q.H, q.A), cold(q.H, q.A, cold_settings);
  constexpr int kSamples = 3000;
  long warm_iterations = 0, cold_iterations = 0;
  int constrained = 0, warm_started = 0;
  double worst = 0.0;
  for (int t = 0; t < kSamples; ++t) {
    const Eigen::VectorXd g = dmc_gradient(q, t);
    const QpResult rw = warm.solve(g, q.lb, q.ub, q.l, q.u);
    const QpResult rc = cold.solve(g, q.lb, q.ub, q.l, q.u);
    ASSERT_EQ(rw.status, QpStatus::kSolved) << "sample " << t;
    ASSERT_EQ(rc.status, QpStatus::kSolved) << "sample " << t;
    EXPECT_FALSE(rc.warm_started);
    // The optimum is unique (H > 0): both starts must find it, to rounding on cond(H) ~ 1e3.
    const double e = (warm.x() - cold.x()).lpNorm<Eigen::Infinity>() /
                     (1.0 + cold.x().lpNorm<Eigen::Infinity>());
    EXPECT_LE(e, 1e-12) << "sample " << t;
    worst = std::max(worst, e);
    warm_iterations += rw.iterations;
    cold_iterations += rc.iterations;
    constrained += warm.active_set().empty() ? 0 : 1;
    warm_started += rw.warm_started ? 1 : 0;
  }
  std::printf(
      "[qp] DMC sequence, %d samples (%d constrained): iterations warm %ld, cold %ld; %d warm "
      "starts accepted; worst |x_warm - x_cold| %.2e\n",
      kSamples, constrained, warm_iterations, cold_iterations, warm_started, worst);
  // The sequence must keep limits active most of the time, or the comparison says nothing.
  EXPECT_GT(constrained, kSamples / 2);
  EXPECT_GT(warm_started, kSamples / 2);
  EXPECT_LT(2 * warm_iterations, cold_iterations);
}

TEST(QpSolverWarmStart, FallsBackToColdStartWhenThePreviousSetIsDualInfeasible) {
  const DmcQp q = dmc_qp();
  QpSolver qp(q.H, q.A);
  const Eigen::VectorXd g = dmc_gradient(q, 100);
  ASSERT_EQ(qp.solve(g, q.lb, q.ub, q.l, q.u).status, QpStatus::kSolved);
  ASSERT_FALSE(qp.active_set().empty());
  // Same problem again: the remembered set is the optimum, no iteration needed.
  const QpResult again = qp.solve(g, q.lb, q.ub, q.l, q.u);
  EXPECT_TRUE(again.warm_started);
  EXPECT_EQ(again.iterations, 0);
  // The opposite gradient pushes away from every remembered limit: negative multipliers.
  const Eigen::VectorXd flipped = -g;
  const QpResult r = qp.solve(flipped, q.lb, q.ub, q.l, q.u);
  ASSERT_EQ(r.status, QpStatus::kSolved);
  EXPECT_FALSE(r.warm_started);
  QpSolver fresh(q.H, q.A);
  ASSERT_EQ(fresh.solve(flipped, q.lb, q.ub, q.l, q.u).status, QpStatus::kSolved);
  EXPECT_LE((qp.x() - fresh.x()).lpNorm<Eigen::Infinity>(), 1e-12);
  // A remembered limit that no longer exists also forces a cold start.
  ASSERT_EQ(qp.solve(g, q.lb, q.ub, q.l, q.u).status, QpStatus::kSolved);
  const QpConstraint first = qp.active_set()[0];
  Eigen::VectorXd lb = q.lb, ub = q.ub, l = q.l, u = q.u;
  Eigen::VectorXd& side = first.is_bound ? (first.side == QpSide::kLower ? lb : ub)
                                         : (first.side == QpSide::kLower ? l : u);
  side(first.index) = first.side == QpSide::kLower ? -kInf : kInf;
  EXPECT_FALSE(qp.solve(g, lb, ub, l, u).warm_started);
  // reset() forgets the set.
  ASSERT_EQ(qp.solve(g, q.lb, q.ub, q.l, q.u).status, QpStatus::kSolved);
  qp.reset();
  EXPECT_TRUE(qp.active_set().empty());
  EXPECT_FALSE(qp.solve(g, q.lb, q.ub, q.l, q.u).warm_started);
}

TEST(QpSolverWarmStart, KeptFactorsStayAccurateOverALongRun) {
  // 100000 warm solves accumulate Givens rotations on the kept J; the result must still match
  // a solver that starts cold, to the same rounding level as a single solve.
  const DmcQp q = dmc_qp();
  QpSolver warm(q.H, q.A);
  for (int t = 0; t < 100000; ++t) {
    ASSERT_EQ(warm.solve(dmc_gradient(q, t % 7919 * 13), q.lb, q.ub, q.l, q.u).status,
              QpStatus::kSolved);
  }
  QpSettings cold_settings;
  cold_settings.warm_start = false;
  QpSolver cold(q.H, q.A, cold_settings);
  for (int t = 0; t < 50; ++t) {
    const Eigen::VectorXd g = dmc_gradient(q, 40 * t);
    ASSERT_EQ(warm.solve(g, q.lb, q.ub, q.l, q.u).status, QpStatus::kSolved);
    ASSERT_EQ(cold.solve(g, q.lb, q.ub, q.l, q.u).status, QpStatus::kSolved);
    EXPECT_LE((warm.x() - cold.x()).lpNorm<Eigen::Infinity>(), 1e-12);
  }
}

TEST(QpSolverIterationCap, IsRespectedAndReported) {
  // H = I, x_unc = 10 * ones, every x_k <= 1: a cold start adds the 8 bounds one by one.
  constexpr Eigen::Index kN = 8;
  const Eigen::MatrixXd H = Eigen::MatrixXd::Identity(kN, kN);
  const Eigen::VectorXd g = Eigen::VectorXd::Constant(kN, -10.0);
  const Eigen::VectorXd lb = Eigen::VectorXd::Constant(kN, -kInf);
  const Eigen::VectorXd ub = Eigen::VectorXd::Ones(kN);
  const Eigen::VectorXd none(0);
  const double f_star = static_cast<double>(kN) * (0.5 - 10.0);
  for (int cap = 0; cap <= static_cast<int>(kN); ++cap) {
    QpSettings s;
    s.max_iterations = cap;
    QpSolver qp(H, Eigen::MatrixXd(0, kN), s);
    const QpResult r = qp.solve(g, lb, ub, none, none);
    EXPECT_EQ(r.iterations, cap);
    if (cap < static_cast<int>(kN)) {
      EXPECT_EQ(r.status, QpStatus::kIterationLimit);
      EXPECT_EQ(qp.active_set().size(), static_cast<std::size_t>(cap));
      // As documented: the last dual iterate, not primal feasible, objective a lower bound.
      EXPECT_FALSE(qp.satisfies(qp.x(), lb, ub, none, none));
      EXPECT_LT(r.objective, f_star);
      EXPECT_TRUE(r.blocking.is_bound);
      EXPECT_EQ(r.blocking.side, QpSide::kUpper);
      for (const QpConstraint& c : qp.active_set()) EXPECT_NE(c.index, r.blocking.index);
    } else {
      EXPECT_EQ(r.status, QpStatus::kSolved);
      EXPECT_NEAR(r.objective, f_star, 1e-12);
    }
  }
}

TEST(QpSolverIterationCap, TruncatedIteratesAreLowerBoundsOnRandomProblems) {
  std::mt19937 rng{42};
  int truncated = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const auto n = static_cast<Eigen::Index>(uniform_int(rng, 2, 10));
    const Problem p = random_problem(rng, Kind::kGeneral, n, false);
    QpSolver full(p.H, p.A, test_settings());
    const QpResult ref = full.solve(p.g, p.lb, p.ub, p.l, p.u);
    ASSERT_EQ(ref.status, QpStatus::kSolved);
    const double f_scale = 1.0 + std::abs(ref.objective) + 0.5 * full.x().dot(p.H * full.x());
    for (int cap = 0; cap < ref.iterations; ++cap) {
      QpSettings s = test_settings();
      s.max_iterations = cap;
      QpSolver qp(p.H, p.A, s);
      const QpResult r = qp.solve(p.g, p.lb, p.ub, p.l, p.u);
      ASSERT_EQ(r.status, QpStatus::kIterationLimit) << "trial " << trial << " cap " << cap;
      EXPECT_EQ(r.iterations, cap);
      // Weak duality: f(x) <= q(u) <= f*; rounding on the objective's scale.
      EXPECT_LE(r.objective, ref.objective + 1e-12 * f_scale) << "trial " << trial;
      EXPECT_GE(r.blocking.index, 0);
      ++truncated;
    }
  }
  EXPECT_GT(truncated, 300);
}

TEST(QpSolverInfeasible, ContradictoryLimitsAreReportedBeforeAnyStep) {
  const Eigen::MatrixXd H = Eigen::MatrixXd::Identity(3, 3);
  const Eigen::MatrixXd A = Eigen::MatrixXd::Ones(2, 3);
  QpSolver qp(H, A);
  const Eigen::Vector3d g(1.0, -2.0, 3.0);
  const Eigen::VectorXd lb = Eigen::VectorXd::Constant(3, -5.0), ub = -lb;
  Eigen::VectorXd l = Eigen::VectorXd::Constant(2, -1.0), u = -l;
  l(1) = 2.0;  // l > u on row 1
  const QpResult r = qp.solve(g, lb, ub, l, u);
  EXPECT_EQ(r.status, QpStatus::kInfeasible);
  EXPECT_EQ(r.iterations, 0);
  EXPECT_EQ(r.blocking, (QpConstraint{false, 1, QpSide::kLower}));
  EXPECT_EQ(qp.x(), Eigen::Vector3d(-1.0, 2.0, -3.0));  // the unconstrained minimiser
  Eigen::VectorXd lb2 = lb;
  lb2(2) = kInf;  // lower bound +inf: nothing satisfies it
  l(1) = -1.0;
  EXPECT_EQ(qp.solve(g, lb2, ub, l, u).blocking, (QpConstraint{true, 2, QpSide::kLower}));
  // Equal limits are an equality, not a contradiction; limits crossed within the tolerance too.
  l(1) = u(1) = 0.5;
  EXPECT_EQ(qp.solve(g, lb, ub, l, u).status, QpStatus::kSolved);
  EXPECT_NEAR(A.row(1).dot(qp.x()), 0.5, 1e-14);
  l(1) = 0.5 + 1e-12;
  EXPECT_EQ(qp.solve(g, lb, ub, l, u).status, QpStatus::kSolved);
}

TEST(QpSolverInfeasible, ConflictingRowsAreFoundByTheDualMethod) {
  // x1 + x2 >= 2 with x1, x2 <= 0.5: detected after the two bounds are active.
  const Eigen::MatrixXd H = Eigen::MatrixXd::Identity(2, 2);
  const Eigen::MatrixXd A = Eigen::MatrixXd::Ones(1, 2);
  QpSolver qp(H, A);
  const Eigen::Vector2d g(0.0, 0.0), lb(-kInf, -kInf), ub(0.5, 0.5);
  const Eigen::VectorXd l = Eigen::VectorXd::Constant(1, 2.0);
  const Eigen::VectorXd u = Eigen::VectorXd::Constant(1, kInf);
  const QpResult r = qp.solve(g, lb, ub, l, u);
  EXPECT_EQ(r.status, QpStatus::kInfeasible);
  EXPECT_GE(r.iterations, 1);
  EXPECT_FALSE(qp.satisfies(qp.x(), lb, ub, l, u));
}

TEST(QpSolverInfeasible, NonFiniteDataAreRejected) {
  const DmcQp q = dmc_qp();
  QpSolver qp(q.H, q.A);
  const Eigen::VectorXd g = dmc_gradient(q, 10);
  ASSERT_EQ(qp.solve(g, q.lb, q.ub, q.l, q.u).status, QpStatus::kSolved);
  Eigen::VectorXd bad_g = g;
  bad_g(3) = kInf;
  QpResult r = qp.solve(bad_g, q.lb, q.ub, q.l, q.u);
  EXPECT_EQ(r.status, QpStatus::kInfeasible);
  EXPECT_TRUE(qp.x().array().isNaN().all());
  EXPECT_TRUE(qp.active_set().empty());
  Eigen::VectorXd bad_u = q.u;
  bad_u(2) = std::numeric_limits<double>::quiet_NaN();
  r = qp.solve(g, q.lb, q.ub, q.l, bad_u);
  EXPECT_EQ(r.status, QpStatus::kInfeasible);
  EXPECT_TRUE(qp.x().array().isNaN().all());
  // The next good sample solves normally, from a cold start.
  r = qp.solve(g, q.lb, q.ub, q.l, q.u);
  EXPECT_EQ(r.status, QpStatus::kSolved);
  EXPECT_FALSE(r.warm_started);
}

TEST(QpSolverRealTime, SolveIsAllocationFree) {
  ASSERT_TRUE(test::allocation_counter_works());
  const DmcQp q = dmc_qp();
  QpSettings cold_settings;
  cold_settings.warm_start = false;
  QpSolver warm(q.H, q.A), cold(q.H, q.A, cold_settings);
  std::vector<Eigen::VectorXd> gs;
  for (int t = 0; t < 500; ++t) gs.push_back(dmc_gradient(q, 7 * t));
  Eigen::VectorXd x_unc(q.H.rows());
  Eigen::VectorXd bad_u = q.u;
  bad_u(0) = std::numeric_limits<double>::quiet_NaN();
  int statuses[kQpStatusCount] = {};
  QpSolver copy = warm;
  const test::AllocationCounter counter;
  for (int i = 0; i < 10000; ++i) {
    const Eigen::VectorXd& g = gs[static_cast<std::size_t>(i % 500)];
    warm.unconstrained(g, x_unc);
    if (!warm.satisfies(x_unc, q.lb, q.ub, q.l, q.u)) {
      ++statuses[static_cast<int>(warm.solve(g, q.lb, q.ub, q.l, q.u).status)];
    }
    if (i % 10 == 0) ++statuses[static_cast<int>(cold.solve(g, q.lb, q.ub, q.l, q.u).status)];
    if (i % 100 == 0) ++statuses[static_cast<int>(cold.solve(g, q.lb, q.ub, q.l, bad_u).status)];
    if (i % 1000 == 0) copy = warm;  // documented: assignment between equal sizes
  }
  EXPECT_EQ(counter.count(), 0U);
  EXPECT_GT(statuses[static_cast<int>(QpStatus::kSolved)], 5000);
  EXPECT_EQ(statuses[static_cast<int>(QpStatus::kInfeasible)], 100);
}

}  // namespace
}  // namespace flexctl::mpc
