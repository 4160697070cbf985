// The constrained DMC move problem (ConstrainedDmc) against an independent solve: the same QP
// written from its physical statement (dynamic matrix built here from the step coefficients,
// limits as one-sided inequalities) and solved by enumerating active sets; and invariants on
// closed-loop runs: hard limits on every planned first move, soft limits that cannot hold, the
// iteration-cap fallback.

#include "flexctl/mpc/constrained.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "flexctl/mpc/dmc.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "mpc/test_models.hpp"

namespace flexctl::mpc {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

/// One-sided inequality c' x <= b of the reference problem; `pair` ties the two sides of one
/// two-sided limit (both in one active set would be contradictory).
struct Inequality {
  Eigen::VectorXd c;
  double b = 0.0;
  int pair = -1;
  bool slack_bound = false;  // s >= 0
};

/// The problem as the issue states it, in its own terms: minimise
///   J = (e - D du)' Q (e - D du) + du' R du + rho sum s + eps sum s^2
/// over x = [du; s] subject to |du_jk| <= rate_j, min_j <= u_prev_j + sum_{l<=k} du_jl <= max_j,
/// and for every finite soft side of CV i and k = 1..P_i: y_ik = f_ik + (D du)_ik <= max_i + s
/// (upper) or >= min_i - s (lower), s >= 0. D is built here from the step coefficients (Eq. 25).
struct Reference {
  Eigen::MatrixXd H;  // Hessian of J: 2 [D'QD + R, 0; 0, eps I]
  Eigen::VectorXd g;  // gradient of J at 0: [-2 D'Q e; rho]
  std::vector<Inequality> ineq;
  Eigen::Index n_moves = 0;
};

Eigen::MatrixXd dynamic_matrix_here(const DmcModel& m) {
  Eigen::MatrixXd D = Eigen::MatrixXd::Zero(m.rows(), m.cols());
  for (int i = 0; i < m.n_cv(); ++i) {
    for (int j = 0; j < m.n_mv(); ++j) {
      const StepModel& s = m.cv(i).models[static_cast<std::size_t>(j)];
      for (int k = 0; k < m.cv(i).prediction_horizon; ++k) {
        for (int l = 0; l < m.mv(j).move_horizon && l <= k; ++l) {
          D(m.row_offset(i) + k, m.col_offset(j) + l) = s.a(k - l + 1);
        }
      }
    }
  }
  return D;
}

Reference reference_problem(const DmcModel& m, const DmcLimits& lim, const Eigen::VectorXd& e,
                            const Eigen::VectorXd& f, const Eigen::VectorXd& u_prev, double eps) {
  const Eigen::MatrixXd D = dynamic_matrix_here(m);
  Eigen::Index ns = 0;
  for (const CvLimits& c : lim.cvs) ns += std::isfinite(c.max) + std::isfinite(c.min);
  const Eigen::Index nc = m.cols();
  const Eigen::Index n = nc + ns;
  Reference ref;
  ref.n_moves = nc;
  Eigen::MatrixXd Q = Eigen::MatrixXd::Zero(m.rows(), m.rows());
  for (int i = 0; i < m.n_cv(); ++i) {
    Q.diagonal().segment(m.row_offset(i), m.cv(i).prediction_horizon).setConstant(m.cv(i).weight);
  }
  Eigen::MatrixXd R = Eigen::MatrixXd::Zero(nc, nc);
  for (int j = 0; j < m.n_mv(); ++j) {
    R.diagonal().segment(m.col_offset(j), m.mv(j).move_horizon).setConstant(m.mv(j).lambda);
  }
  ref.H = Eigen::MatrixXd::Zero(n, n);
  ref.H.topLeftCorner(nc, nc) = 2.0 * (D.transpose() * Q * D + R);
  ref.H.diagonal().tail(ns).setConstant(2.0 * eps);
  ref.g = Eigen::VectorXd::Zero(n);
  ref.g.head(nc) = -2.0 * D.transpose() * Q * e;
  ref.g.tail(ns).setConstant(lim.soft_penalty);

  int pair = 0;
  auto add = [&](const Eigen::VectorXd& c, double lo, double hi, bool slack_bound = false) {
    if (std::isfinite(hi)) ref.ineq.push_back({c, hi, pair, slack_bound});
    if (std::isfinite(lo)) ref.ineq.push_back({-c, -lo, pair, slack_bound});
    ++pair;
  };
  for (int j = 0; j < m.n_mv(); ++j) {
    const MvLimits& ml = lim.mvs[static_cast<std::size_t>(j)];
    Eigen::VectorXd cum = Eigen::VectorXd::Zero(n);
    for (int k = 0; k < m.mv(j).move_horizon; ++k) {
      Eigen::VectorXd unit = Eigen::VectorXd::Zero(n);
      unit(m.col_offset(j) + k) = 1.0;
      add(unit, -ml.rate_v, ml.rate_v);
      cum(m.col_offset(j) + k) = 1.0;
      add(cum, ml.min_v - u_prev(j), ml.max_v - u_prev(j));
    }
  }
  Eigen::Index slack = nc;
  for (int i = 0; i < m.n_cv(); ++i) {
    const CvLimits& c = lim.cvs[static_cast<std::size_t>(i)];
    for (const bool upper : {true, false}) {
      if (!std::isfinite(upper ? c.max : c.min)) continue;
      Eigen::VectorXd sk = Eigen::VectorXd::Zero(n);
      sk(slack) = 1.0;
      add(sk, 0.0, kInf, true);
      for (int k = 0; k < m.cv(i).prediction_horizon; ++k) {
        const Eigen::Index r = m.row_offset(i) + k;
        Eigen::VectorXd row = Eigen::VectorXd::Zero(n);
        row.head(nc) = D.row(r).transpose();
        if (upper) {
          row(slack) = -1.0;
          add(row, -kInf, c.max - f(r));
        } else {
          row(slack) = 1.0;
          add(row, c.min - f(r), kInf);
        }
      }
      ++slack;
    }
  }
  return ref;
}

struct RefSolution {
  Eigen::VectorXd x;
  double objective = kInf;
  bool only_slack_bounds = true;  // the optimum's active set holds nothing but s >= 0
};

// A candidate counts as feasible within this margin: far above the rounding of the small KKT
// solves (cond <= 1e6 here, ~1e-10), far below the limits' own scale (0.05..2).
constexpr double kRefFeasTol = 1e-9;

/// Brute force: the minimiser of J on every subset of at most n inequalities held as
/// equalities (KKT system by full-pivot LU, skipped when singular); the best feasible one is the
/// optimum (strictly convex QP: the optimum is the minimiser on its own active set).
RefSolution enumerate(const Reference& ref) {
  const auto n = ref.g.size();
  const auto m = static_cast<int>(ref.ineq.size());
  RefSolution best;
  std::vector<int> subset;
  auto try_subset = [&] {
    const auto q = static_cast<Eigen::Index>(subset.size());
    Eigen::MatrixXd K = Eigen::MatrixXd::Zero(n + q, n + q);
    Eigen::VectorXd rhs(n + q);
    K.topLeftCorner(n, n) = ref.H;
    rhs.head(n) = -ref.g;
    for (Eigen::Index a = 0; a < q; ++a) {
      const Inequality& c = ref.ineq[static_cast<std::size_t>(subset[static_cast<std::size_t>(a)])];
      K.block(0, n + a, n, 1) = c.c;
      K.block(n + a, 0, 1, n) = c.c.transpose();
      rhs(n + a) = c.b;
    }
    const Eigen::FullPivLU<Eigen::MatrixXd> lu(K);
    if (!lu.isInvertible()) return;
    const Eigen::VectorXd x = lu.solve(rhs).head(n);
    for (const Inequality& c : ref.ineq) {
      if (c.c.dot(x) > c.b + kRefFeasTol * (1.0 + std::abs(c.b))) return;
    }
    const double obj = 0.5 * x.dot(ref.H * x) + ref.g.dot(x);
    if (obj < best.objective) {
      best = {x, obj, std::all_of(subset.begin(), subset.end(), [&](int s) {
                return ref.ineq[static_cast<std::size_t>(s)].slack_bound;
              })};
    }
  };
  // Depth-first over increasing index lists, never both sides of one limit.
  auto recurse = [&](auto&& self, int start) -> void {
    try_subset();
    if (static_cast<Eigen::Index>(subset.size()) == n) return;
    for (int i = start; i < m; ++i) {
      const int p = ref.ineq[static_cast<std::size_t>(i)].pair;
      if (std::any_of(subset.begin(), subset.end(),
                      [&](int s) { return ref.ineq[static_cast<std::size_t>(s)].pair == p; })) {
        continue;
      }
      subset.push_back(i);
      self(self, i + 1);
      subset.pop_back();
    }
  };
  recurse(recurse, 0);
  return best;
}

double uniform(std::mt19937& rng, double a, double b) {
  return std::uniform_real_distribution<double>(a, b)(rng);
}

/// Hard limits of the first moves, checked exactly (no tolerance: the solve clamps rounding).
void expect_hard_limits(const DmcLimits& lim, const DmcModel& m, const Eigen::VectorXd& u_prev,
                        const Eigen::VectorXd& du, const std::string& where) {
  for (int j = 0; j < m.n_mv(); ++j) {
    const MvLimits& ml = lim.mvs[static_cast<std::size_t>(j)];
    EXPECT_LE(std::abs(du(j)), ml.rate_v) << where << " MV " << j;
    EXPECT_LE(u_prev(j) + du(j), ml.max_v) << where << " MV " << j;
    EXPECT_GE(u_prev(j) + du(j), ml.min_v) << where << " MV " << j;
  }
}

TEST(ConstrainedDmcSetup, RejectsLimitsThatDoNotFitTheModel) {
  std::mt19937 rng{42};
  const DmcModel m = make_model(random_models(rng, 2, 1, 40), {5, 5}, {2}, 1.0);
  DmcLimits ok{.mvs = {MvLimits{}}, .cvs = {CvLimits{}, CvLimits{}}};
  EXPECT_NO_THROW(ConstrainedDmc(m, ok));
  DmcLimits bad = ok;
  bad.cvs.pop_back();
  EXPECT_THROW(ConstrainedDmc(m, bad), std::invalid_argument);
  bad = ok;
  bad.mvs[0].rate_v = 0.0;
  EXPECT_THROW(ConstrainedDmc(m, bad), std::invalid_argument);
  bad = ok;
  bad.mvs[0] = MvLimits{.min_v = 1.0, .max_v = -1.0};
  EXPECT_THROW(ConstrainedDmc(m, bad), std::invalid_argument);
  bad = ok;
  bad.cvs[1] = CvLimits{.min = 2.0, .max = 1.0};
  EXPECT_THROW(ConstrainedDmc(m, bad), std::invalid_argument);
  bad = ok;
  bad.soft_penalty = 0.0;
  EXPECT_THROW(ConstrainedDmc(m, bad), std::invalid_argument);
  bad = ok;
  bad.max_iterations = -1;
  EXPECT_THROW(ConstrainedDmc(m, bad), std::invalid_argument);
}

// Random small problems (up to 5 variables, 18 one-sided limits, so that enumeration is cheap):
// the first moves and the cost of the two-tier solve equal the enumerated optimum; the status is
// kUnconstrained exactly when that optimum has no active limit but s >= 0 (then du = K e).
// Penalties from inexact (0.3) to exact (1e4) keep the slacks in play.
TEST(ConstrainedDmc, MovesEqualAnEnumeratedSolveOfTheSameQpOnRandomCases) {
  std::mt19937 rng{42};
  std::normal_distribution<double> n01;
  // The dual active-set solve meets its limits to a relative 1e-9 and its KKT conditions to
  // rounding amplified by cond(H) (<= ~1e4 for these tunings); the enumeration is exact to
  // kRefFeasTol. 1e-7 V on moves of order 1 V, 1e-8 relative on the cost, bound both.
  constexpr double kMoveTol = 1e-7;
  constexpr double kCostTol = 1e-8;
  int cases = 0, unconstrained = 0, with_slack = 0;
  while (cases < 200) {
    const int n_cv = 1 + static_cast<int>(rng() % 2);
    const int n_mv = 1 + static_cast<int>(rng() % 2);
    std::vector<int> P, nu;
    for (int i = 0; i < n_cv; ++i) P.push_back(2 + static_cast<int>(rng() % 2));
    for (int j = 0; j < n_mv; ++j) nu.push_back(1 + static_cast<int>(rng() % 2));
    const DmcModel m =
        make_model(random_models(rng, n_cv, n_mv, 40), P, nu, uniform(rng, 0.05, 2.0));
    DmcLimits lim;
    for (int j = 0; j < n_mv; ++j) {
      MvLimits ml{.rate_v = uniform(rng, 0.05, 1.0)};
      if (rng() % 5 != 0) {
        ml.min_v = uniform(rng, -2.0, -0.2);
        ml.max_v = uniform(rng, 0.2, 2.0);
      }
      lim.mvs.push_back(ml);
    }
    for (int i = 0; i < n_cv; ++i) {
      CvLimits c;
      if (rng() % 2 == 0) c.max = uniform(rng, -0.5, 1.5);
      if (rng() % 2 == 0) c.min = uniform(rng, -1.5, std::min(0.5, c.max));
      lim.cvs.push_back(c);
    }
    const double penalties[] = {0.3, 3.0, 1e4};
    lim.soft_penalty = penalties[rng() % 3];
    ConstrainedDmc qp(m, lim);
    const Eigen::Index n = m.cols() + qp.num_slacks();
    Eigen::VectorXd e(m.rows()), f(m.rows()), u_prev(n_mv);
    for (Eigen::Index r = 0; r < m.rows(); ++r) e(r) = 2.0 * n01(rng);
    for (Eigen::Index r = 0; r < m.rows(); ++r) f(r) = n01(rng);
    for (int j = 0; j < n_mv; ++j) {
      const MvLimits& ml = lim.mvs[static_cast<std::size_t>(j)];
      u_prev(j) = std::isfinite(ml.min_v) ? uniform(rng, ml.min_v, ml.max_v) : n01(rng);
    }
    // The slack curvature is lambda_min(H) by contract; computed here on the Hessian built here.
    const Eigen::MatrixXd D = dynamic_matrix_here(m);
    Eigen::MatrixXd Hm = D.transpose() * m.q().asDiagonal() * D;
    Hm.diagonal() += m.r();
    const double eps = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(Hm, Eigen::EigenvaluesOnly)
                           .eigenvalues()
                           .minCoeff();
    ASSERT_NEAR(qp.slack_curvature(), eps, 1e-9 * eps);
    const Reference ref = reference_problem(m, lim, e, f, u_prev, eps);
    if (n > 5 || ref.ineq.size() > 18) continue;
    ++cases;
    const RefSolution best = enumerate(ref);
    ASSERT_TRUE(std::isfinite(best.objective)) << "case " << cases;  // soft: always feasible

    Eigen::VectorXd du(n_mv);
    const DmcStatus status = qp.solve(e, f, u_prev, du);
    const std::string where = "case " + std::to_string(cases);
    for (int j = 0; j < n_mv; ++j) {
      EXPECT_NEAR(du(j), best.x(m.col_offset(j)), kMoveTol) << where << " MV " << j;
    }
    EXPECT_EQ(status, best.only_slack_bounds ? DmcStatus::kUnconstrained : DmcStatus::kConstrained)
        << where;
    if (status == DmcStatus::kConstrained) {
      Eigen::VectorXd x(n);
      x << qp.planned_moves(), qp.slacks();
      const double cost = 0.5 * x.dot(ref.H * x) + ref.g.dot(x);
      EXPECT_NEAR(cost, best.objective, kCostTol * (1.0 + std::abs(best.objective))) << where;
    }
    expect_hard_limits(lim, m, u_prev, du, where);
    unconstrained += status == DmcStatus::kUnconstrained;
    with_slack += qp.num_slacks() > 0 && best.x.tail(qp.num_slacks()).maxCoeff() > 1e-6;
  }
  // The draw really covers the three regimes.
  EXPECT_GT(unconstrained, 10);
  EXPECT_LT(unconstrained, 180);
  EXPECT_GT(with_slack, 10);
}

TEST(ConstrainedDmc, TakesTheUnconstrainedMoveWhenThePlanMeetsEveryLimit) {
  std::mt19937 rng{7};
  const DmcModel m = make_model(random_models(rng, 2, 2, 60), {30, 15}, {3, 2}, 1.0);
  DmcLimits lim{.mvs = {MvLimits{-100.0, 100.0, 50.0}, MvLimits{-100.0, 100.0, 50.0}},
                .cvs = {CvLimits{-100.0, 100.0}, CvLimits{-100.0, 100.0}}};
  ConstrainedDmc qp(m, lim);
  DmcController c(m);
  c.reset(Eigen::VectorXd::Zero(2));
  const Eigen::VectorXd y = Eigen::VectorXd::Zero(2);
  const Eigen::VectorXd y_sp = Eigen::Vector2d(0.3, -0.2);
  Eigen::VectorXd du_gain(2), du(2);
  c.correct(y);
  c.compute(y, y_sp, du_gain);
  ASSERT_EQ(qp.solve(c.error(), c.free_response(), Eigen::VectorXd::Zero(2), du),
            DmcStatus::kUnconstrained);
  EXPECT_EQ(qp.iterations(), 0);
  // K e and K1 e are the same rows of K: equal to rounding of the two products.
  for (int j = 0; j < 2; ++j) EXPECT_NEAR(du(j), du_gain(j), 1e-12 * (1.0 + std::abs(du_gain(j))));
}

/// A closed loop of a constrained controller on its own step models (the plant is the model's
/// convolution, plus a constant input disturbance on MV 0 from half-way), with setpoint steps
/// large enough to saturate. Every sample's first moves must meet the hard limits exactly;
/// returns the status counts.
std::array<int, kDmcStatusCount> run_closed_loop(std::mt19937& rng, int max_iterations) {
  const int n_cv = 2, n_mv = 2;
  const Eigen::Index nm = 150;
  const auto models = random_models(rng, n_cv, n_mv, nm, 0.05);
  const DmcModel m = make_model(models, {30, 15}, {3, 2}, 0.5, 0.9);
  DmcLimits lim{.mvs = {MvLimits{-1.0, 1.0, 0.2}, MvLimits{-2.0, 2.0, 0.5}},
                .cvs = {CvLimits{-0.5, 1.2}, CvLimits{-0.3, 0.3}},
                .soft_penalty = 1e4,
                .max_iterations = max_iterations};
  ConstrainedDmc qp(m, lim);
  DmcController c(m);
  Eigen::VectorXd y = Eigen::VectorXd::Zero(n_cv);
  c.reset(y);
  std::vector<Eigen::VectorXd> u_hist;
  Eigen::VectorXd u = Eigen::VectorXd::Zero(n_mv), du(n_mv);
  std::array<int, kDmcStatusCount> counts{};
  const int samples = 800;
  for (int t = 0; t < samples; ++t) {
    // y(t) = sum over past held outputs of the impulse response (differences of a).
    y.setZero();
    for (std::size_t tau = 0; tau < u_hist.size(); ++tau) {
      const auto lead = static_cast<Eigen::Index>(u_hist.size() - tau);
      for (int i = 0; i < n_cv; ++i) {
        for (int j = 0; j < n_mv; ++j) {
          const StepModel& s = models[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)];
          const double input =
              u_hist[tau](j) + (j == 0 && static_cast<int>(tau) > samples / 2 ? 0.3 : 0.0);
          y(i) += (s.a(lead) - s.a(lead - 1)) * input;
        }
      }
    }
    const Eigen::VectorXd y_sp =
        (t / 200) % 2 == 0 ? Eigen::Vector2d(1.0, 0.0) : Eigen::Vector2d(-0.3, 0.0);
    c.correct(y);
    c.compute_error(y, y_sp);
    const DmcStatus s = qp.solve(c.error(), c.free_response(), u, du);
    ++counts[static_cast<std::size_t>(s)];
    expect_hard_limits(lim, m, u, du, "t " + std::to_string(t));
    EXPECT_LE(qp.iterations(), 2 * max_iterations);  // two QP tiers, each capped
    if (s == DmcStatus::kIterationLimit) {
      // The documented fallback: the unconstrained plan's first moves clipped into the box.
      for (int j = 0; j < n_mv; ++j) {
        const MvLimits& ml = lim.mvs[static_cast<std::size_t>(j)];
        const double lo = std::max(-ml.rate_v, ml.min_v - u(j));
        const double hi = std::min(ml.rate_v, ml.max_v - u(j));
        EXPECT_EQ(du(j), std::clamp((m.gain() * c.error())(m.col_offset(j)), lo, hi));
      }
    }
    c.commit(du);
    u += du;
    u_hist.push_back(u);
  }
  return counts;
}

// The cap is 100 here, not lab-rig's 50: when the soft limits start to bind, a cold solve of the
// QP with slacks walks the active set along the horizon's near-parallel rows (measured: up to 51
// changes in trial 0 of this run); the cap's own behaviour is the next test's.
TEST(ConstrainedDmc, PlannedFirstMovesNeverBreakAHardLimitInClosedLoop) {
  std::mt19937 rng{42};
  for (int trial = 0; trial < 4; ++trial) {
    const auto counts = run_closed_loop(rng, 100);
    EXPECT_GT(counts[static_cast<std::size_t>(DmcStatus::kConstrained)], 50) << trial;
    EXPECT_GT(counts[static_cast<std::size_t>(DmcStatus::kUnconstrained)], 50) << trial;
    EXPECT_EQ(counts[static_cast<std::size_t>(DmcStatus::kIterationLimit)], 0) << trial;
  }
}

TEST(ConstrainedDmc, IterationCapFallsBackToTheClippedUnconstrainedMove) {
  std::mt19937 rng{42};
  // Cap 0: no constraint may be added, so every sample the plan does not settle is a fallback;
  // cap 1: some solves finish, some do not.
  const auto zero = run_closed_loop(rng, 0);
  EXPECT_EQ(zero[static_cast<std::size_t>(DmcStatus::kConstrained)], 0);
  EXPECT_GT(zero[static_cast<std::size_t>(DmcStatus::kIterationLimit)], 50);
  rng.seed(42);
  const auto one = run_closed_loop(rng, 1);
  EXPECT_GT(one[static_cast<std::size_t>(DmcStatus::kConstrained)], 0);
  EXPECT_GT(one[static_cast<std::size_t>(DmcStatus::kIterationLimit)], 0);
}

// y_1 = f_1 + a_1 du_1 with |du_1| <= rate cannot come below f_1 - |a_1| rate: a soft upper limit
// under that is infeasible as a hard limit. The solve still returns a move, within the hard
// limits, with the slack covering at least the unavoidable violation, and it pushes the output
// down as hard as it may (the penalty is exact).
TEST(ConstrainedDmc, SoftLimitsThatCannotHoldAsHardLimitsStillGiveASolution) {
  std::mt19937 rng{3};
  const DmcModel m = make_model(random_models(rng, 1, 1, 60), {10}, {2}, 0.5);
  const double rate = 0.1;
  const double a1 = m.cv(0).models[0].a(1);
  ASSERT_GT(a1, 0.0);
  DmcLimits lim{.mvs = {MvLimits{-1.0, 1.0, rate}}, .cvs = {CvLimits{-kInf, 0.0}}};
  ConstrainedDmc qp(m, lim);
  const Eigen::VectorXd f = Eigen::VectorXd::Constant(m.rows(), 0.5);
  const Eigen::VectorXd e = Eigen::VectorXd::Constant(m.rows(), -0.1);  // toward 0.4 only
  const Eigen::VectorXd u_prev = Eigen::VectorXd::Zero(1);
  ASSERT_GT(f(0) - a1 * rate, lim.cvs[0].max);  // infeasible as a hard limit
  Eigen::VectorXd du(1);
  ASSERT_EQ(qp.solve(e, f, u_prev, du), DmcStatus::kConstrained);
  expect_hard_limits(lim, m, u_prev, du, "infeasible soft");
  EXPECT_GE(qp.slacks()(0), f(0) - a1 * rate - lim.cvs[0].max - 1e-9);
  EXPECT_DOUBLE_EQ(du(0), -rate);
}

TEST(SchemeConstraints, AreRefusedWithoutThePotentiometerGain) {
  std::mt19937 rng{42};
  const auto m = random_models(rng, 2, 2, 200);
  PlantStepModels models;
  models.ts_s = 0.01;
  for (std::size_t i = 0; i < 2; ++i) {
    for (std::size_t j = 0; j < 2; ++j) models.pair[i][j] = m[i][j];
  }
  ControllerParams params;
  params.constraints.enabled = true;
  EXPECT_THROW((void)make_scheme(params, models, 0.01, 0.3), std::invalid_argument);
  RigLimits rig;
  rig.theta_gain_v_per_rad = 0.4;
  rig.actuators[0] = {.min_v = -24.0, .max_v = 24.0};
  rig.actuators[1] = {.min_v = -200.0, .max_v = 200.0};
  EXPECT_NO_THROW((void)make_scheme(params, models, 0.01, 0.3, rig));
  params.constraints.enabled = false;
  EXPECT_NO_THROW((void)make_scheme(params, models, 0.01, 0.3));
}

// DmcController::update is the whole protocol of one sample: with constraints it must give the
// moves, status and iterations of correct + compute_error + ConstrainedDmc::solve on a twin
// controller, bit for bit, and without them those of correct + compute (the paper's gain).
TEST(DmcControllerUpdate, EqualsTheStepsItComposesWithAndWithoutConstraints) {
  std::mt19937 rng{42};
  const DmcModel m = make_model(random_models(rng, 2, 1, 60), {8, 8}, {2}, 0.5);
  const DmcLimits lim{.mvs = {MvLimits{.min_v = -0.4, .max_v = 0.4, .rate_v = 0.1}},
                      .cvs = {CvLimits{}, CvLimits{}}};
  ConstrainedDmc solver_a(m, lim), solver_b(m, lim);
  DmcController constrained(m), twin(m), plain(m), plain_twin(m);
  constrained.constrain(solver_a);
  const Eigen::VectorXd y0 = Eigen::VectorXd::Zero(2);
  for (DmcController* c : {&constrained, &twin, &plain, &plain_twin}) c->reset(y0);
  solver_b.reset();
  Eigen::VectorXd y(2), y_sp(2), u_prev = Eigen::VectorXd::Zero(1);
  Eigen::VectorXd du_a(1), du_b(1), du_c(1), du_d(1);
  y_sp << 1.0, 0.0;
  int constrained_samples = 0;
  for (int k = 0; k < 200; ++k) {
    y << uniform(rng, -0.2, 0.2), uniform(rng, -0.1, 0.1);
    const DmcStatus s = constrained.update(y, y_sp, u_prev, du_a);
    twin.correct(y);
    twin.compute_error(y, y_sp);
    const DmcStatus s_twin = solver_b.solve(twin.error(), twin.free_response(), u_prev, du_b);
    ASSERT_EQ(s, s_twin) << "sample " << k;
    ASSERT_EQ(du_a(0), du_b(0)) << "sample " << k;
    ASSERT_EQ(constrained.last_iterations(), solver_b.iterations()) << "sample " << k;
    constrained_samples += s == DmcStatus::kConstrained;

    ASSERT_EQ(plain.update(y, y_sp, u_prev, du_c), DmcStatus::kUnconstrained);
    plain_twin.correct(y);
    plain_twin.compute(y, y_sp, du_d);
    ASSERT_EQ(du_c(0), du_d(0)) << "sample " << k;
    ASSERT_EQ(plain.last_iterations(), 0);

    u_prev(0) += du_a(0);
    constrained.commit(du_a);
    twin.commit(du_a);
    plain.commit(du_c);
    plain_twin.commit(du_c);
  }
  EXPECT_GT(constrained_samples, 0);  // the limits bound, so the QP path was exercised
}

TEST(DmcControllerUpdate, RefusesASolverBuiltOnAnotherModel) {
  std::mt19937 rng{42};
  const DmcModel m = make_model(random_models(rng, 1, 1, 40), {5}, {2}, 1.0);
  const DmcModel other = make_model(random_models(rng, 1, 1, 40), {5}, {2}, 1.0);
  ConstrainedDmc solver(other, DmcLimits{.mvs = {MvLimits{}}, .cvs = {CvLimits{}}});
  DmcController c(m);
  EXPECT_THROW(c.constrain(solver), std::invalid_argument);
}

}  // namespace
}  // namespace flexctl::mpc
