// DMC core against independent computations: a direct least-squares solve of Eq. 36, the direct
// (non-recursive) form of Eq. 29, closed forms of the PDT and of the tail rule.

#include "flexctl/mpc/dmc.hpp"

#include <gtest/gtest.h>

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "flexctl/mpc/profile.hpp"
#include "mpc/test_models.hpp"
#include "support/alloc_counter.hpp"

namespace flexctl::mpc {
namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();

TEST(StepModelTest, IntegratingTailIsExactOnARamp) {
  // a_k = 0.3 k: the constant-slope rule must continue it exactly (integers times 0.3, no error
  // beyond the rounding of one multiply-add).
  Eigen::VectorXd a(50);
  for (Eigen::Index k = 0; k < a.size(); ++k) a(k) = 0.3 * static_cast<double>(k + 1);
  const StepModel m(a, true);
  for (Eigen::Index k = 1; k <= 500; ++k) {
    EXPECT_NEAR(m.a(k), 0.3 * static_cast<double>(k), 1e-12 * static_cast<double>(k)) << k;
  }
  EXPECT_DOUBLE_EQ(m.a(0), 0.0);
  EXPECT_NEAR(m.slope(), 0.3, 1e-14);
}

TEST(StepModelTest, SelfRegulatingTailHoldsTheLastCoefficient) {
  const StepModel m(Eigen::Vector3d(0.5, 0.9, 1.0), false);
  EXPECT_DOUBLE_EQ(m.a(3), 1.0);
  EXPECT_DOUBLE_EQ(m.a(40), 1.0);
  EXPECT_DOUBLE_EQ(m.slope(), 0.0);
}

TEST(StepModelTest, RejectsBadCoefficients) {
  EXPECT_THROW(StepModel(Eigen::VectorXd::Ones(1), false), std::invalid_argument);
  Eigen::VectorXd a = Eigen::VectorXd::Ones(5);
  a(2) = std::nan("");
  EXPECT_THROW(StepModel(a, false), std::invalid_argument);
}

TEST(DynamicMatrixTest, ColumnsAreShiftedStepResponses) {
  Eigen::VectorXd a(6);
  a << 1, 2, 3, 4, 5, 6;
  const Eigen::MatrixXd A = build_dynamic_matrix(StepModel(a, false), 4, 3);
  Eigen::MatrixXd expected(4, 3);
  expected << 1, 0, 0,  //
      2, 1, 0,          //
      3, 2, 1,          //
      4, 3, 2;
  EXPECT_EQ(A, expected);
}

TEST(DynamicMatrixTest, MimoBlocksAreStackedRowsByCvColumnsByMv) {
  std::mt19937 rng{42};
  const auto models = random_models(rng, 2, 2, 200);
  const DmcModel m = make_model(models, {10, 16}, {2, 3}, 0.1);
  ASSERT_EQ(m.rows(), 26);
  ASSERT_EQ(m.cols(), 5);
  for (int i = 0; i < 2; ++i) {
    for (int j = 0; j < 2; ++j) {
      const int P = i == 0 ? 10 : 16;
      const int nu = j == 0 ? 2 : 3;
      EXPECT_EQ(m.A().block(m.row_offset(i), m.col_offset(j), P, nu),
                build_dynamic_matrix(
                    models[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)], P, nu))
          << "block " << i << j;
    }
  }
  EXPECT_EQ(m.q().head(10), Eigen::VectorXd::Constant(10, 1.0));
  EXPECT_EQ(m.q().tail(16), Eigen::VectorXd::Constant(16, 2.0));
}

TEST(DmcModelTest, RejectsInconsistentSpecs) {
  std::mt19937 rng{1};
  const auto models = random_models(rng, 1, 1, 50);
  EXPECT_THROW(make_model(models, {60}, {2}, 0.1), std::invalid_argument);   // P > Nm
  EXPECT_THROW(make_model(models, {10}, {11}, 0.1), std::invalid_argument);  // nu > P
  EXPECT_THROW(make_model(models, {10}, {2}, -1.0), std::invalid_argument);  // lambda < 0
}

// Eq. 36 solved directly: minimise ||Q^1/2 (e - A du)||^2 + du' R du as the stacked least-squares
// problem [Q^1/2 A; R^1/2] du = [Q^1/2 e; 0] by Householder QR, never forming A^T Q A.
TEST(DmcModelTest, FirstMoveEqualsDirectLeastSquaresSolve) {
  std::mt19937 rng{42};
  std::normal_distribution<double> n01;
  for (int trial = 0; trial < 200; ++trial) {
    const int n_cv = 1 + trial % 2;
    const int n_mv = 1 + (trial / 2) % 2;
    std::uniform_int_distribution<int> p_dist(4, 30), nu_dist(1, 4);
    std::vector<int> P, nu;
    for (int i = 0; i < n_cv; ++i) P.push_back(p_dist(rng));
    for (int j = 0; j < n_mv; ++j) nu.push_back(std::min(nu_dist(rng), P.front()));
    const double lambda = std::pow(10.0, std::uniform_real_distribution<double>(-3, 1)(rng));
    const DmcModel m = make_model(random_models(rng, n_cv, n_mv, 120), P, nu, lambda);

    Eigen::VectorXd e(m.rows());
    for (Eigen::Index r = 0; r < e.size(); ++r) e(r) = n01(rng);
    const Eigen::VectorXd du = m.gain() * e;

    Eigen::MatrixXd S(m.rows() + m.cols(), m.cols());
    S << m.q().cwiseSqrt().asDiagonal() * m.A(), Eigen::MatrixXd(m.r().cwiseSqrt().asDiagonal());
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(S.rows());
    rhs.head(m.rows()) = m.q().cwiseSqrt().asDiagonal() * e;
    const Eigen::VectorXd ref = S.householderQr().solve(rhs);

    // Normal equations lose up to cond(H) * eps relative to the QR solution; 100 covers the
    // accumulation constants of both factorisations at these sizes.
    const double tol = 100.0 * m.hessian_condition() * kEps * (1.0 + ref.norm());
    ASSERT_LT((du - ref).cwiseAbs().maxCoeff(), tol) << "trial " << trial;
    for (int j = 0; j < m.n_mv(); ++j) {
      EXPECT_DOUBLE_EQ((m.first_move_gain() * e)(j), du(m.col_offset(j)));
    }
  }
}

// The recursive profile (ring, bias, tail rule, deferred far part) against Eq. 29 in direct form:
// yhat(t+k | t) = y0 + sum_{tau < t} sum_j a_j(t + k - tau) du_j(tau) + sum_{tau <= t} d(tau),
// at every lead the controller may read (0..max P + 1) of every sample.
TEST(DmcControllerTest, StoredProfileEqualsDirectFormOfEq29) {
  std::mt19937 rng{42};
  std::normal_distribution<double> n01;
  const Eigen::Index nm = 80;
  const auto models = random_models(rng, 2, 2, nm);
  const DmcModel m = make_model(models, {10, 16}, {2, 3}, 0.1);
  DmcController c(m);
  const Eigen::Vector2d y0(0.3, -0.1);
  c.reset(y0);

  const Eigen::Index max_lead = 16 + 1;  // longest P + 1
  std::vector<Eigen::Vector2d> moves;
  Eigen::Vector2d d_sum = Eigen::Vector2d::Zero();
  for (int t = 0; t < 400; ++t) {
    const Eigen::Vector2d y = y0 + Eigen::Vector2d(n01(rng), n01(rng));
    c.correct(y);
    d_sum += c.last_correction();
    for (int i = 0; i < 2; ++i) {
      for (Eigen::Index k = 0; k <= max_lead; ++k) {
        double direct = y0(i) + d_sum(i);
        for (std::size_t tau = 0; tau < moves.size(); ++tau) {
          const Eigen::Index age = t - static_cast<Eigen::Index>(tau) + k;
          for (int j = 0; j < 2; ++j) {
            direct += models[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)].a(age) *
                      moves[tau](j);
          }
        }
        // Sums of ~400 terms of O(10) magnitude: 1e-9 absolute is far above their rounding.
        ASSERT_NEAR(c.predicted(i, k), direct, 1e-9) << "t " << t << " cv " << i << " k " << k;
      }
    }
    const Eigen::Vector2d du(n01(rng), n01(rng));
    c.commit(du);
    moves.push_back(du);
  }
}

/// One shape of controller for the profile cross-check below.
struct ProfileShape {
  int n_cv;
  int n_mv;
  Eigen::Index nm;
  std::vector<int> P;
};

// PredictedProfiles on its own against the direct form of Eq. 29, over shapes that reach every
// path of the deferred far part: a model much longer than the window, an Nm that is no multiple of
// the block, chunks that end short, a window that covers the whole model (nothing deferred), and
// a reset in the middle of a block, which must drop the far work still pending. Some moves are
// exactly zero, as a saturated or idle MV gives. No per-sample call may allocate.
TEST(PredictedProfilesTest, ReadWindowEqualsDirectFormAcrossShapesAndResets) {
  // Sums of up to ~700 terms of O(10) magnitude: 1e-9 absolute is far above their rounding.
  constexpr double kTol = 1e-9;
  ASSERT_TRUE(test::allocation_counter_works());
  const std::vector<ProfileShape> shapes = {
      {1, 1, 300, {30}}, {2, 1, 157, {30, 15}}, {2, 2, 40, {10, 16}}, {1, 1, 20, {12}}};
  std::mt19937 rng{42};
  std::normal_distribution<double> n01;
  std::bernoulli_distribution idle(0.2);
  for (const ProfileShape& shape : shapes) {
    const auto models = random_models(rng, shape.n_cv, shape.n_mv, shape.nm);
    const DmcModel m =
        make_model(models, shape.P, std::vector<int>(static_cast<std::size_t>(shape.n_mv), 1), 0.1);
    PredictedProfiles prof(m);
    const int max_p = *std::max_element(shape.P.begin(), shape.P.end());
    ASSERT_EQ(prof.read_limit(), std::min<Eigen::Index>(max_p + 1, shape.nm));

    const int samples = 2 * static_cast<int>(shape.nm) + 100;
    const int reset_at = static_cast<int>(shape.nm) + 13;  // not a multiple of the block
    Eigen::VectorXd y0 = Eigen::VectorXd::Zero(shape.n_cv);
    Eigen::VectorXd d_sum = Eigen::VectorXd::Zero(shape.n_cv);
    std::vector<Eigen::VectorXd> moves;
    Eigen::VectorXd du(shape.n_mv);
    std::uint64_t allocations = 0;
    for (int t = 0; t < samples; ++t) {
      if (t == 0 || t == reset_at) {
        for (int i = 0; i < shape.n_cv; ++i) y0(i) = n01(rng);
        const test::AllocationCounter counter;
        prof.reset(y0);
        allocations += counter.count();
        d_sum.setZero();
        moves.clear();
      }
      for (int i = 0; i < shape.n_cv; ++i) {
        const double d = 0.1 * n01(rng);
        const test::AllocationCounter counter;
        prof.add_correction(i, d);
        allocations += counter.count();
        d_sum(i) += d;
      }
      for (int i = 0; i < shape.n_cv; ++i) {
        for (Eigen::Index k = 0; k <= prof.read_limit(); ++k) {
          double direct = y0(i) + d_sum(i);
          for (std::size_t tau = 0; tau < moves.size(); ++tau) {
            const Eigen::Index age = static_cast<Eigen::Index>(moves.size() - tau) + k;
            for (int j = 0; j < shape.n_mv; ++j) {
              direct += models[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)].a(age) *
                        moves[tau](j);
            }
          }
          const test::AllocationCounter counter;
          const double stored = prof.at(i, k);
          allocations += counter.count();
          ASSERT_NEAR(stored, direct, kTol)
              << "Nm " << shape.nm << " t " << t << " cv " << i << " k " << k;
        }
      }
      for (int j = 0; j < shape.n_mv; ++j) du(j) = idle(rng) ? 0.0 : n01(rng);
      {
        const test::AllocationCounter counter;
        prof.commit(du);
        allocations += counter.count();
      }
      moves.push_back(du);
    }
    EXPECT_EQ(allocations, 0u) << "Nm " << shape.nm;
  }
}

TEST(DmcControllerTest, BumplessResetHoldsTheOutputsAtASteadySetpoint) {
  std::mt19937 rng{7};
  const DmcModel m = make_model(random_models(rng, 2, 2, 100), {10, 16}, {2, 3}, 0.1, 0.9);
  DmcController c(m);
  const Eigen::Vector2d y(0.7, 0.0);
  c.reset(y);
  for (int t = 0; t < 50; ++t) {
    Eigen::Vector2d du;
    c.correct(y);
    c.compute(y, y, du);
    // Profile flat at the measurement and setpoint equal to it: any move would be a bump.
    EXPECT_EQ(du, Eigen::Vector2d::Zero()) << t;
    c.commit(du);
  }
}

TEST(PdtTest, FirstOrderMatchesTheSumFormOfEq32) {
  const double alpha = pdt_alpha(0.01, 2.5);
  EXPECT_NEAR(alpha, std::exp(-0.004), 1e-15);
  const double y = 0.1;
  const double ysp = 0.3125;
  for (int k = 1; k <= 30; ++k) {
    double sum = 0.0;
    for (int h = 1; h <= k; ++h) sum += std::pow(alpha, h - 1);
    const double eq32 = std::pow(alpha, k) * y + (1.0 - alpha) * ysp * sum;
    EXPECT_NEAR(pdt_value(PdtShape::kFirstOrder, alpha, k, y, ysp), eq32, 1e-14) << k;
  }
  EXPECT_EQ(pdt_alpha(0.01, 0.0), 0.0);
  EXPECT_EQ(pdt_value(PdtShape::kFirstOrder, 0.0, 1, y, ysp), ysp);
}

TEST(PdtTest, CriticallyDampedStartsFlatAndNeverOvershoots) {
  const double ts = 0.01;
  const double tau = 0.5;
  const double alpha = pdt_alpha(ts, tau);
  const double y = 0.0;
  const double ysp = 1.0;
  double prev = y;
  for (int k = 1; k <= 2000; ++k) {
    const double s = pdt_value(PdtShape::kCriticallyDamped, alpha, k, y, ysp);
    const double t = k * ts;
    EXPECT_NEAR(s, 1.0 - (1.0 + t / tau) * std::exp(-t / tau), 1e-12) << k;
    EXPECT_GE(s, prev);
    EXPECT_LE(s, ysp);
    prev = s;
  }
  // Zero initial slope: the first step is second order in Ts / tau.
  EXPECT_LT(pdt_value(PdtShape::kCriticallyDamped, alpha, 1, y, ysp), (ts / tau) * (ts / tau));
}

/// The plant is the step-response model itself (a convolution of the moves): on the exact model
/// DMC must settle every CV on its setpoint with finite moves. Finite-horizon DMC is not stable
/// for every tuning, so the horizons are drawn where it is guaranteed in practice: P at least
/// the 95 % settling time of the slowest pair (the paper's own rule), few moves.
TEST(PdtTest, ControllerErrorUsesExactlyThePdtValueOfEveryLead) {
  // The controller precomputes alpha^k; its trajectory must stay bit-identical to pdt_value.
  std::mt19937 rng{11};
  for (const PdtShape shape : {PdtShape::kFirstOrder, PdtShape::kCriticallyDamped}) {
    std::vector<CvSpec> cvs;
    const std::vector<std::vector<StepModel>> models = random_models(rng, 2, 1, 100);
    for (int i = 0; i < 2; ++i) {
      CvSpec cv;
      cv.models = models[static_cast<std::size_t>(i)];
      cv.prediction_horizon = i == 0 ? 30 : 12;
      cv.pdt_alpha = i == 0 ? 0.996 : 0.0;
      cv.pdt_shape = shape;
      cvs.push_back(cv);
    }
    const DmcModel m(std::move(cvs), {MvSpec{3, 0.1}});
    DmcController c(m);
    const Eigen::Vector2d y(0.3, -0.02);
    const Eigen::Vector2d y_sp(0.8, 0.0);
    c.reset(y);
    c.correct(y);
    c.compute_error(y, y_sp);
    for (int i = 0; i < 2; ++i) {
      for (int k = 1; k <= m.cv(i).prediction_horizon; ++k) {
        const Eigen::Index row = m.row_offset(i) + k - 1;
        EXPECT_EQ(c.error()(row),
                  pdt_value(shape, m.cv(i).pdt_alpha, k, y(i), y_sp(i)) - c.free_response()(row))
            << "CV " << i << " k " << k;
      }
    }
  }
}

TEST(DmcControllerTest, RandomModelsAndHorizonsSettleOnTheExactModel) {
  std::mt19937 rng{42};
  for (int trial = 0; trial < 60; ++trial) {
    const int n_cv = 1 + trial % 2;
    const int n_mv = n_cv;  // square plants: every setpoint is reachable
    const Eigen::Index nm = 150;
    const auto models = random_models(rng, n_cv, n_mv, nm, 0.3);
    std::uniform_int_distribution<int> p_dist(40, 80), nu_dist(1, 3);
    std::vector<int> P, nu;
    for (int i = 0; i < n_cv; ++i) P.push_back(p_dist(rng));
    for (int j = 0; j < n_mv; ++j) nu.push_back(nu_dist(rng));
    const DmcModel m = make_model(models, P, nu, 5.0, 0.8);
    DmcController c(m);
    Eigen::VectorXd y = Eigen::VectorXd::Zero(n_cv);
    Eigen::VectorXd ysp(n_cv);
    for (int i = 0; i < n_cv; ++i) ysp(i) = 1.0 - 2.0 * i;
    c.reset(y);
    std::vector<Eigen::VectorXd> moves;
    Eigen::VectorXd du(n_mv);
    for (int t = 0; t < 1500; ++t) {
      y.setZero();
      for (std::size_t tau = 0; tau < moves.size(); ++tau) {
        for (int i = 0; i < n_cv; ++i) {
          for (int j = 0; j < n_mv; ++j) {
            y(i) += models[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)].a(
                        t - static_cast<Eigen::Index>(tau)) *
                    moves[tau](j);
          }
        }
      }
      c.correct(y);
      c.compute(y, ysp, du);
      ASSERT_TRUE(du.allFinite()) << "trial " << trial << " t " << t;
      c.commit(du);
      moves.push_back(du);
    }
    // On the exact model the corrections vanish and the loop is offset-free: 1e-6 leaves room
    // for the slowest closed-loop pole of these random tunings after 1500 samples.
    EXPECT_LT((y - ysp).cwiseAbs().maxCoeff(), 1e-6) << "trial " << trial;
    EXPECT_LT(c.last_correction().cwiseAbs().maxCoeff(), 1e-9) << "trial " << trial;
  }
}

}  // namespace
}  // namespace flexctl::mpc
