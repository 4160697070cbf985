// Toeplitz normal equations, Levinson solve and ridge/GCV fits against dense references.

#include "flexctl/identification/fir.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace flexctl::identification {
namespace {

/// Levinson against dense Cholesky: both are backward stable to a modest multiple of the
/// condition number (about 1e3 for these systems) times eps, so 1e-10 relative is generous.
constexpr double kSolveTolerance = 1e-10;

::testing::AssertionResult near_relative(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b,
                                         double tol) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) {
    return ::testing::AssertionFailure()
           << "shape " << a.rows() << "x" << a.cols() << " vs " << b.rows() << "x" << b.cols();
  }
  const double scale = b.cwiseAbs().maxCoeff();
  Eigen::Index r = 0;
  Eigen::Index c = 0;
  const double worst = (a - b).cwiseAbs().maxCoeff(&r, &c);
  if (worst <= tol * scale) return ::testing::AssertionSuccess();
  std::ostringstream os;
  os.precision(17);
  os << "relative error " << worst / scale << " > " << tol << " at (" << r << "," << c
     << "): " << a(r, c) << " vs " << b(r, c);
  return ::testing::AssertionFailure() << os.str();
}

Eigen::MatrixXd toeplitz(const Eigen::VectorXd& t) {
  const Eigen::Index n = t.size();
  Eigen::MatrixXd m(n, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j < n; ++j) m(i, j) = t(std::abs(i - j));
  }
  return m;
}

/// A record that starts and ends at rest: zeros, a random input, then n zeros.
std::vector<double> rest_padded_input(std::mt19937& rng, int head, int body, int tail) {
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<double> u(static_cast<std::size_t>(head + body + tail), 0.0);
  for (int i = 0; i < body; ++i) u[static_cast<std::size_t>(head + i)] = g(rng);
  return u;
}

/// The dense regressor [U X] of the FIR model, rows [first_row, L).
Eigen::MatrixXd dense_regressor(const std::vector<double>& u, Eigen::Index n,
                                Eigen::Index first_row, const Eigen::MatrixXd& x) {
  const auto length = static_cast<Eigen::Index>(u.size());
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(length - first_row, n + x.cols());
  for (Eigen::Index t = first_row; t < length; ++t) {
    for (Eigen::Index k = 1; k <= n; ++k) {
      if (t - k >= 0) a(t - first_row, k - 1) = u[static_cast<std::size_t>(t - k)];
    }
    for (Eigen::Index j = 0; j < x.cols(); ++j) a(t - first_row, n + j) = x(t, j);
  }
  return a;
}

TEST(SolveToeplitz, MatchesDenseCholeskyAndTraceOfInverse) {
  std::mt19937 rng{42};
  const std::vector<double> u = rest_padded_input(rng, 0, 400, 0);
  const Eigen::Index n = 120;
  // First column: autocorrelation of a random sequence (positive semi-definite).
  Eigen::VectorXd t = Eigen::VectorXd::Zero(n);
  for (Eigen::Index j = 0; j < n; ++j) {
    for (std::size_t s = 0; s + static_cast<std::size_t>(j) < u.size(); ++s) {
      t(j) += u[s] * u[s + static_cast<std::size_t>(j)];
    }
  }
  const double lambda = 0.3;
  Eigen::MatrixXd b = Eigen::MatrixXd::Random(n, 3);
  const ToeplitzSolution s = solve_toeplitz(t, lambda, b);
  Eigen::MatrixXd dense = toeplitz(t);
  dense.diagonal().array() += lambda;
  const Eigen::LLT<Eigen::MatrixXd> llt(dense);
  ASSERT_EQ(llt.info(), Eigen::Success);
  EXPECT_TRUE(near_relative(s.x, llt.solve(b), kSolveTolerance));
  const double trace = llt.solve(Eigen::MatrixXd::Identity(n, n)).trace();
  EXPECT_NEAR(s.trace_inverse, trace, kSolveTolerance * trace);
}

TEST(SolveToeplitz, OneByOneAndIndefiniteAndBadInput) {
  const ToeplitzSolution one =
      solve_toeplitz(Eigen::VectorXd::Constant(1, 4.0), 0.0, Eigen::MatrixXd::Constant(1, 1, 2.0));
  EXPECT_DOUBLE_EQ(one.x(0, 0), 0.5);
  EXPECT_DOUBLE_EQ(one.trace_inverse, 0.25);
  Eigen::VectorXd indefinite(3);
  indefinite << 1.0, 2.0, 0.0;
  EXPECT_THROW((void)solve_toeplitz(indefinite, 0.0, Eigen::MatrixXd::Ones(3, 1)),
               std::domain_error);
  EXPECT_THROW((void)solve_toeplitz(indefinite, -1.0, Eigen::MatrixXd::Ones(3, 1)),
               std::invalid_argument);
  EXPECT_THROW((void)solve_toeplitz(indefinite, 0.0, Eigen::MatrixXd::Ones(2, 1)),
               std::invalid_argument);
}

class FirFixture : public ::testing::Test {
 protected:
  static constexpr Eigen::Index kN = 40;
  static constexpr Eigen::Index kFirstRow = 11;

  FirFixture() {
    std::mt19937 rng{7};
    u_ = rest_padded_input(rng, 10, 300, kN);
    const auto length = static_cast<Eigen::Index>(u_.size());
    h_.resize(kN);
    for (Eigen::Index k = 0; k < kN; ++k) {
      h_(k) = std::exp(-0.1 * static_cast<double>(k)) * std::cos(0.5 * static_cast<double>(k));
    }
    x_.resize(length, 2);
    for (Eigen::Index t = 0; t < length; ++t) {
      x_(t, 0) = 1.0;
      x_(t, 1) = static_cast<double>(t) / static_cast<double>(length);
    }
    std::normal_distribution<double> noise(0.0, 0.05);
    y_ = Eigen::MatrixXd::Zero(length, 2);
    for (Eigen::Index t = 0; t < length; ++t) {
      double conv = 0.0;
      for (Eigen::Index k = 1; k <= kN && k <= t; ++k) {
        conv += h_(k - 1) * u_[static_cast<std::size_t>(t - k)];
      }
      y_(t, 0) = conv + 0.3 - 0.2 * x_(t, 1) + noise(rng);
      y_(t, 1) = -2.0 * conv + noise(rng);
    }
  }

  std::vector<double> u_;
  Eigen::VectorXd h_;
  Eigen::MatrixXd x_;
  Eigen::MatrixXd y_;
};

TEST_F(FirFixture, NormalEquationsMatchTheDenseRegressor) {
  const FirNormalEquations eq = fir_normal_equations(u_, y_, kN, kFirstRow, x_);
  const Eigen::MatrixXd a = dense_regressor(u_, kN, kFirstRow, x_);
  const Eigen::MatrixXd ata = a.transpose() * a;
  const Eigen::MatrixXd aty = a.transpose() * y_.bottomRows(a.rows());
  EXPECT_EQ(eq.rows, a.rows());
  EXPECT_TRUE(near_relative(toeplitz(eq.r), ata.topLeftCorner(kN, kN), 1e-13))
      << "U^T U must be exactly Toeplitz for a record that starts and ends at rest";
  EXPECT_TRUE(near_relative(eq.c, aty.topRows(kN), 1e-13));
  EXPECT_TRUE(near_relative(eq.q, ata.topRightCorner(kN, 2), 1e-13));
  EXPECT_TRUE(near_relative(eq.xx, ata.bottomRightCorner(2, 2), 1e-13));
  EXPECT_TRUE(near_relative(eq.cx, aty.bottomRows(2), 1e-13));
  EXPECT_TRUE(
      near_relative(eq.yy, y_.bottomRows(a.rows()).colwise().squaredNorm().transpose(), 1e-13));
}

TEST_F(FirFixture, RefusesRecordsThatDoNotEndAtRest) {
  std::vector<double> u = u_;
  u.back() = 1.0;
  EXPECT_THROW((void)fir_normal_equations(u, y_, kN, kFirstRow), std::invalid_argument);
  u = u_;
  u[2] = 1.0;  // before first_row - 1
  EXPECT_THROW((void)fir_normal_equations(u, y_, kN, kFirstRow), std::invalid_argument);
  u = u_;
  u[100] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW((void)fir_normal_equations(u, y_, kN, kFirstRow), std::invalid_argument);
}

TEST_F(FirFixture, FixedRidgeMatchesTheDenseBorderedSolve) {
  const FirNormalEquations eq = fir_normal_equations(u_, y_, kN, kFirstRow, x_);
  FirOptions options;
  options.rule = LambdaRule::kFixed;
  options.fixed_relative = 1e-2;
  const std::vector<FirFit> fits = fit_fir(eq, options);
  ASSERT_EQ(fits.size(), 2u);
  const double lambda = options.fixed_relative * eq.r(0);

  // Dense reference: ridge on the FIR part only.
  const Eigen::MatrixXd a = dense_regressor(u_, kN, kFirstRow, x_);
  Eigen::MatrixXd m = a.transpose() * a;
  m.diagonal().head(kN).array() += lambda;
  const Eigen::LLT<Eigen::MatrixXd> llt(m);
  const Eigen::MatrixXd m_inv = llt.solve(Eigen::MatrixXd::Identity(kN + 2, kN + 2));
  const Eigen::MatrixXd hat = a * m_inv * a.transpose();
  const Eigen::MatrixXd cov = m_inv * (a.transpose() * a) * m_inv;
  for (int j = 0; j < 2; ++j) {
    SCOPED_TRACE("target " + std::to_string(j));
    const Eigen::VectorXd y = y_.col(j).tail(a.rows());
    const Eigen::VectorXd beta = llt.solve(a.transpose() * y);
    const FirFit& f = fits[static_cast<std::size_t>(j)];
    EXPECT_TRUE(near_relative(f.h, beta.head(kN), kSolveTolerance));
    EXPECT_TRUE(near_relative(f.extra, beta.tail(2), kSolveTolerance));
    EXPECT_NEAR(f.rss, (y - a * beta).squaredNorm(), 1e-9 * y.squaredNorm());
    EXPECT_NEAR(f.dof, hat.trace(), 1e-9 * hat.trace());
    EXPECT_TRUE(near_relative(f.extra_covariance_factor, cov.bottomRightCorner(2, 2), 1e-8));
    EXPECT_DOUBLE_EQ(f.lambda, lambda);
  }
}

TEST_F(FirFixture, GcvPicksTheMinimumOfTheDenseScore) {
  const FirNormalEquations eq = fir_normal_equations(u_, y_, kN, kFirstRow, x_);
  const std::vector<FirFit> fits = fit_fir(eq);
  const Eigen::MatrixXd a = dense_regressor(u_, kN, kFirstRow, x_);
  const auto dense_gcv = [&](double lambda, int j) {
    Eigen::MatrixXd m = a.transpose() * a;
    m.diagonal().head(kN).array() += lambda;
    const Eigen::MatrixXd hat = a * m.llt().solve(a.transpose());
    const Eigen::VectorXd y = y_.col(j).tail(a.rows());
    const double rows = static_cast<double>(a.rows());
    const double rss = (y - hat * y).squaredNorm();
    const double left = rows - hat.trace();
    return rows * rss / (left * left);
  };
  for (int j = 0; j < 2; ++j) {
    SCOPED_TRACE("target " + std::to_string(j));
    const FirFit& f = fits[static_cast<std::size_t>(j)];
    const double at = dense_gcv(f.lambda, j);
    EXPECT_NEAR(f.gcv, at, 1e-9 * at);
    // A local minimum: 5 % either side is no better (the search resolves 0.008 decade).
    EXPECT_LE(at, dense_gcv(f.lambda * 1.05, j) * (1.0 + 1e-9));
    EXPECT_LE(at, dense_gcv(f.lambda / 1.05, j) * (1.0 + 1e-9));
    // And the fit recovers the impulse response to about the noise level: sigma = 0.05 on 300
    // white input samples gives a coefficient error of about 0.05 / sqrt(300) = 0.003.
    const double gain = j == 0 ? 1.0 : -2.0;
    EXPECT_LT((f.h - gain * h_).cwiseAbs().maxCoeff(), 0.02 * std::abs(gain));
  }
}

TEST_F(FirFixture, ReducedEquationsHoldACoefficientFixed) {
  // Holding the constant at b0 and keeping only the trend must equal the equations of
  // y - b0 * 1 with the trend alone.
  const FirNormalEquations eq = fir_normal_equations(u_, y_, kN, kFirstRow, x_);
  Eigen::MatrixXd held = Eigen::MatrixXd::Zero(2, 2);
  held(0, 0) = 0.25;
  held(0, 1) = -0.5;
  const FirNormalEquations r = eq.reduced({1}, held);
  Eigen::MatrixXd y = y_;
  y.col(0).array() -= 0.25;
  y.col(1).array() += 0.5;
  const FirNormalEquations direct = fir_normal_equations(u_, y, kN, kFirstRow, x_.rightCols(1));
  EXPECT_TRUE(near_relative(r.c, direct.c, 1e-12));
  EXPECT_TRUE(near_relative(r.yy, direct.yy, 1e-12));
  EXPECT_TRUE(near_relative(r.q, direct.q, 1e-12));
  EXPECT_TRUE(near_relative(r.xx, direct.xx, 1e-12));
  EXPECT_TRUE(near_relative(r.cx, direct.cx, 1e-12));
  EXPECT_THROW((void)eq.reduced({2}, held), std::invalid_argument);
}

TEST(SolveToeplitz, IllConditionedPulseSystemStillMatchesCholesky) {
  // The normal matrix of two 0.5 s pulses at 10 ms (the motor plan): a triangle
  // autocorrelation whose spectrum has zeros every 2 Hz. With lambda = 1e-4 r(0) its condition
  // number is about 1e6, so agreement to 1e-8 shows Levinson is as good as Cholesky here.
  const Eigen::Index n = 600;
  const Eigen::Index w = 50;
  Eigen::VectorXd t = Eigen::VectorXd::Zero(n);
  for (Eigen::Index j = 0; j < w; ++j) t(j) = 2.0 * static_cast<double>(w - j);
  const double lambda = 1e-4 * t(0);
  const Eigen::MatrixXd b = Eigen::MatrixXd::Random(n, 2);
  const ToeplitzSolution s = solve_toeplitz(t, lambda, b);
  Eigen::MatrixXd dense = toeplitz(t);
  dense.diagonal().array() += lambda;
  const Eigen::LLT<Eigen::MatrixXd> llt(dense);
  EXPECT_TRUE(near_relative(s.x, llt.solve(b), 1e-8));
  const double trace = llt.solve(Eigen::MatrixXd::Identity(n, n)).trace();
  EXPECT_NEAR(s.trace_inverse, trace, 1e-8 * trace);
}

TEST(FitFir, NoiseFreeDataIsRecoveredExactly) {
  std::mt19937 rng{3};
  const Eigen::Index n = 25;
  const std::vector<double> u = rest_padded_input(rng, 5, 200, static_cast<int>(n));
  const auto length = static_cast<Eigen::Index>(u.size());
  Eigen::VectorXd h(n);
  for (Eigen::Index k = 0; k < n; ++k) h(k) = 1.0 / static_cast<double>(k + 1);
  Eigen::MatrixXd y = Eigen::MatrixXd::Zero(length, 1);
  for (Eigen::Index t = 0; t < length; ++t) {
    for (Eigen::Index k = 1; k <= n && k <= t; ++k) {
      y(t, 0) += h(k - 1) * u[static_cast<std::size_t>(t - k)];
    }
  }
  const std::vector<FirFit> fits = fit_fir(fir_normal_equations(u, y, n, 6));
  // GCV goes to the smallest lambda of its range (1e-8 r(0)), whose bias is ~1e-8.
  EXPECT_TRUE(near_relative(fits[0].h, h, 1e-6));
}

TEST(FitFir, RejectsAnInputWithoutEnergyAndBadOptions) {
  const std::vector<double> u(50, 0.0);
  const Eigen::MatrixXd y = Eigen::MatrixXd::Zero(50, 1);
  EXPECT_THROW((void)fit_fir(fir_normal_equations(u, y, 5, 1)), std::domain_error);
  std::vector<double> v(50, 0.0);
  v[3] = 1.0;
  const FirNormalEquations eq = fir_normal_equations(v, y, 5, 1);
  FirOptions bad;
  bad.min_log10 = 3.0;
  bad.max_log10 = -3.0;
  EXPECT_THROW((void)fit_fir(eq, bad), std::invalid_argument);
  bad = FirOptions{};
  bad.rule = LambdaRule::kFixed;
  bad.fixed_relative = -1.0;
  EXPECT_THROW((void)fit_fir(eq, bad), std::invalid_argument);
}

}  // namespace
}  // namespace flexctl::identification
