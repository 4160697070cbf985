// ERA realisation against systems whose order and poles are known: seeded random stable LTI
// systems (with and without an integrator) and the exact ZOH beam of the paper simulation.

#include "flexctl/mpc/realization.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "flexctl/hal/beam_model.hpp"

namespace flexctl::mpc {
namespace {

/// A discrete system x+ = A x + B u, y = C x.
struct Lti {
  Eigen::MatrixXd A, B, C;
};

/// Seeded random stable system: `pairs` lightly to moderately damped complex pole pairs and
/// `reals` real poles in real block-diagonal form, dense random B and C.
Lti random_stable(std::mt19937& rng, int pairs, int reals, int p, int m) {
  std::uniform_real_distribution<double> radius(0.6, 0.97), angle(0.05, 2.5), real(-0.5, 0.9),
      entry(-1.0, 1.0);
  const int n = 2 * pairs + reals;
  Lti s{Eigen::MatrixXd::Zero(n, n), Eigen::MatrixXd(n, m), Eigen::MatrixXd(p, n)};
  for (int k = 0; k < pairs; ++k) {
    const double r = radius(rng);
    const double a = angle(rng);
    s.A.block(2 * k, 2 * k, 2, 2) << r * std::cos(a), -r * std::sin(a), r * std::sin(a),
        r * std::cos(a);
  }
  for (int k = 0; k < reals; ++k) s.A(2 * pairs + k, 2 * pairs + k) = real(rng);
  for (Eigen::Index i = 0; i < s.B.size(); ++i) s.B.data()[i] = entry(rng);
  for (Eigen::Index i = 0; i < s.C.size(); ++i) s.C.data()[i] = entry(rng);
  return s;
}

/// Adds an integrator driven by MV 0 and seen by CV 0 with the given slope per sample.
Lti with_integrator(const Lti& s, double slope) {
  const Eigen::Index n = s.A.rows();
  Lti out{Eigen::MatrixXd::Zero(n + 1, n + 1), Eigen::MatrixXd::Zero(n + 1, s.B.cols()),
          Eigen::MatrixXd::Zero(s.C.rows(), n + 1)};
  out.A.topLeftCorner(n, n) = s.A;
  out.A(n, n) = 1.0;
  out.B.topRows(n) = s.B;
  out.B(n, 0) = 1.0;
  out.C.leftCols(n) = s.C;
  out.C(0, n) = slope;
  return out;
}

Eigen::MatrixXd step_of(const Lti& s, int mv, Eigen::Index nm) {
  Eigen::MatrixXd y(nm, s.C.rows());
  Eigen::VectorXd x = Eigen::VectorXd::Zero(s.A.rows());
  for (Eigen::Index k = 0; k < nm; ++k) {
    x = s.A * x + s.B.col(mv);
    y.row(k) = (s.C * x).transpose();
  }
  return y;
}

std::vector<std::vector<StepModel>> step_models(const Lti& s, Eigen::Index nm,
                                                bool integrating_00) {
  const auto p = static_cast<std::size_t>(s.C.rows());
  const auto m = static_cast<int>(s.B.cols());
  std::vector<std::vector<StepModel>> out(p);
  for (int j = 0; j < m; ++j) {
    const Eigen::MatrixXd y = step_of(s, j, nm);
    for (std::size_t i = 0; i < p; ++i) {
      out[i].emplace_back(y.col(static_cast<Eigen::Index>(i)), integrating_00 && i == 0 && j == 0);
    }
  }
  return out;
}

/// Every eigenvalue of `got` lies within tol of one of `want` and the counts agree.
void expect_same_poles(const Eigen::MatrixXd& got, const Eigen::MatrixXd& want, double tol) {
  const Eigen::VectorXcd g = Eigen::EigenSolver<Eigen::MatrixXd>(got, false).eigenvalues();
  const Eigen::VectorXcd w = Eigen::EigenSolver<Eigen::MatrixXd>(want, false).eigenvalues();
  ASSERT_EQ(g.size(), w.size());
  std::vector<bool> used(static_cast<std::size_t>(w.size()), false);
  for (Eigen::Index i = 0; i < g.size(); ++i) {
    double best = 1e300;
    Eigen::Index at = -1;
    for (Eigen::Index j = 0; j < w.size(); ++j) {
      if (used[static_cast<std::size_t>(j)]) continue;
      if (std::abs(g(i) - w(j)) < best) {
        best = std::abs(g(i) - w(j));
        at = j;
      }
    }
    ASSERT_GE(at, 0);
    used[static_cast<std::size_t>(at)] = true;
    EXPECT_LT(best, tol) << "realised pole " << g(i) << " vs plant pole " << w(at);
  }
}

// Exact data in double precision: the realised step response reproduces the coefficients to
// a few hundred ulps of their peak; 1e-9 leaves room for the conditioning of lightly damped
// poles (|p| up to 0.97).
constexpr double kRandomFitTolerance = 1e-9;
// Poles of a random system recovered to this absolute accuracy in the z-plane.
constexpr double kRandomPoleTolerance = 1e-7;

TEST(RealizationTest, RandomStableSystemRecoversOrderPolesAndStepResponse) {
  std::mt19937 rng{42};
  for (int trial = 0; trial < 5; ++trial) {
    const Lti s = random_stable(rng, 3, 2, 2, 2);
    const Realization r = realize(step_models(s, 400, false), 0.01);
    EXPECT_EQ(r.order(), 8) << "trial " << trial;
    EXPECT_EQ(r.integrator_states, 0);
    EXPECT_LT(r.fit.worst_relative_error, kRandomFitTolerance) << "trial " << trial;
    if (r.order() == 8) expect_same_poles(r.A, s.A, kRandomPoleTolerance);
    // Singular values are reported descending.
    for (Eigen::Index i = 1; i < r.hankel_singular_values.size(); ++i) {
      EXPECT_LE(r.hankel_singular_values(i), r.hankel_singular_values(i - 1));
    }
  }
}

TEST(RealizationTest, IntegratingPairGetsAnExactPoleAtOneAndKeepsItsSlope) {
  std::mt19937 rng{7};
  for (int trial = 0; trial < 5; ++trial) {
    const Lti s = with_integrator(random_stable(rng, 2, 1, 2, 2), 0.05);
    // The final slope a_Nm - a_{Nm-1} is exact only once the transient has died out (as for
    // the DMC tail rule): with poles up to |p| = 0.97, 0.97^1200 = 1e-16.
    const Eigen::Index nm = 1200;
    const Realization r = realize(step_models(s, nm, true), 0.01);
    ASSERT_EQ(r.order(), 6) << "trial " << trial;
    ASSERT_EQ(r.integrator_states, 1);
    EXPECT_LT(r.fit.worst_relative_error, kRandomFitTolerance) << "trial " << trial;
    // The integrator block is the identity to the last bit, so the pole is exactly 1.
    EXPECT_EQ(r.A(5, 5), 1.0);
    EXPECT_EQ(r.A.row(5).head(5).cwiseAbs().maxCoeff(), 0.0);
    EXPECT_EQ(r.A.col(5).head(5).cwiseAbs().maxCoeff(), 0.0);
    expect_same_poles(r.A, s.A, kRandomPoleTolerance);
    // Beyond Nm the realisation continues the ramp like the plant (and like the DMC tail rule).
    const Eigen::VectorXd far = step_response(r, 0, 0, 3 * nm);
    const Eigen::MatrixXd truth = step_of(s, 0, 3 * nm);
    EXPECT_NEAR(far(3 * nm - 1), truth(3 * nm - 1, 0), kRandomFitTolerance * truth(3 * nm - 1, 0));
  }
}

/// Beam step models of the paper simulation: PlantParams{} defaults, Ts = 10 ms, Nm = 3000.
class BeamRealizationTest : public ::testing::Test {
 protected:
  static constexpr double kTs = 0.01;
  static constexpr Eigen::Index kNm = 3000;
  static void SetUpTestSuite() {
    model_ = new hal::BeamModel(hal::PlantParams{});
    const Eigen::MatrixXd sm = hal::step_responses(*model_, hal::kMotorInput, kTs, kNm);
    const Eigen::MatrixXd sp = hal::step_responses(*model_, hal::kPztInput, kTs, kNm);
    pairs_ = new std::vector<std::vector<StepModel>>{
        {StepModel(sm.col(hal::kThetaOutput), true), StepModel(sp.col(hal::kThetaOutput), false)},
        {StepModel(sm.col(hal::kVibrationOutput), false),
         StepModel(sp.col(hal::kVibrationOutput), false)}};
  }
  static void TearDownTestSuite() {
    delete model_;
    delete pairs_;
  }
  static const StepModel& pair(int cv, int mv) {
    return (*pairs_)[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)];
  }
  static hal::BeamModel* model_;
  static std::vector<std::vector<StepModel>>* pairs_;
};
hal::BeamModel* BeamRealizationTest::model_ = nullptr;
std::vector<std::vector<StepModel>>* BeamRealizationTest::pairs_ = nullptr;

// The brief's acceptance level for the beam: realised step responses within 1e-6 of each pair's
// peak |a| over Nm.
constexpr double kBeamFitTolerance = 1e-6;
// Realised poles against the eigenvalues of the exact ZOH plant (absolute, z-plane).
constexpr double kBeamPoleTolerance = 1e-6;

TEST_F(BeamRealizationTest, FullPlantIsRealisedAtThePlantOrderWithinTolerance) {
  const Realization r = realize(*pairs_, kTs);
  // n = 2 (N + 1) = 10 for N = 4 modes: the rigid angle (exact integrator), the hub velocity
  // and four modal pairs.
  EXPECT_EQ(r.order(), model_->n_states());
  EXPECT_EQ(r.integrator_states, 1);
  for (int i = 0; i < 2; ++i) {
    for (int j = 0; j < 2; ++j) {
      EXPECT_LT(r.fit.max_relative_error(i, j), kBeamFitTolerance) << "pair " << i << j;
      // The report agrees with an independent evaluation of the realised step response.
      const Eigen::VectorXd a = step_response(r, i, j, kNm);
      const Eigen::VectorXd& want = pair(i, j).coefficients();
      const double err = (a - want).cwiseAbs().maxCoeff() / want.cwiseAbs().maxCoeff();
      EXPECT_NEAR(err, r.fit.max_relative_error(i, j), 1e-3 * err + 1e-15);
    }
  }
  const hal::ZohPlant z = hal::discretise_zoh(model_->A(), model_->B(), kTs);
  expect_same_poles(r.A, z.Ad, kBeamPoleTolerance);
}

TEST_F(BeamRealizationTest, ControllerSubsetsHaveTheirMinimalOrders) {
  // theta <- v_m sees every mode (the coupled modes move the hub): order 10 with the integrator.
  const Realization nc = realize({{pair(0, 0)}}, kTs);
  EXPECT_EQ(nc.order(), 10);
  EXPECT_EQ(nc.integrator_states, 1);
  EXPECT_LT(nc.fit.worst_relative_error, kBeamFitTolerance);
  // (theta, vib) <- v_m, the MC / MP motor controller.
  const Realization mc = realize({{pair(0, 0)}, {pair(1, 0)}}, kTs);
  EXPECT_EQ(mc.order(), 10);
  EXPECT_LT(mc.fit.worst_relative_error, kBeamFitTolerance);
  // vib <- v_p: the PZT exerts no net torque, so the rigid angle is not reachable from v_p and
  // the model drops it: 4 modal pairs and the hub-velocity pole.
  const Realization pc = realize({{pair(1, 1)}}, kTs);
  EXPECT_EQ(pc.order(), 9);
  EXPECT_EQ(pc.integrator_states, 0);
  EXPECT_LT(pc.fit.worst_relative_error, kBeamFitTolerance);
}

TEST_F(BeamRealizationTest, ShortHankelSideRealisesTheSameSystemAsTheSquareHankel) {
  // The default Hankel is 50 block rows x 150 block columns; the square 150 x 150 one of the
  // same window is the reference. Exact data of an order-10 system: both must find order 10,
  // the plant's poles and a fit within the beam tolerance.
  RealizationOptions square;
  square.hankel_block_rows = kDefaultHankelBlocks;
  const hal::ZohPlant z = hal::discretise_zoh(model_->A(), model_->B(), kTs);
  for (const auto& models :
       {std::vector<std::vector<StepModel>>{{pair(0, 0)}},
        std::vector<std::vector<StepModel>>{{pair(0, 0), pair(0, 1)}}, *pairs_}) {
    const Realization fast = realize(models, kTs);
    const Realization ref = realize(models, kTs, square);
    EXPECT_EQ(fast.order(), ref.order());
    EXPECT_EQ(fast.order(), model_->n_states());
    EXPECT_LT(fast.fit.worst_relative_error, kBeamFitTolerance);
    EXPECT_LT(ref.fit.worst_relative_error, kBeamFitTolerance);
    expect_same_poles(fast.A, ref.A, kBeamPoleTolerance);
    expect_same_poles(fast.A, z.Ad, kBeamPoleTolerance);
    // Each Hankel side bounds the number of singular values.
    EXPECT_EQ(fast.hankel_singular_values.size(),
              std::min<Eigen::Index>(kDefaultHankelBlockRows * fast.n_cv(),
                                     kDefaultHankelBlocks * fast.n_mv()));
  }
  // Rows never exceed the columns, and a short side that cannot hold max_order states is
  // widened to hold them.
  RealizationOptions tall;
  tall.hankel_blocks = 20;
  tall.hankel_block_rows = 200;
  EXPECT_EQ(realize({{pair(0, 0)}}, kTs, tall).hankel_singular_values.size(), 20);
  RealizationOptions big_order;
  big_order.max_order = 80;
  EXPECT_EQ(realize({{pair(0, 0)}}, kTs, big_order).hankel_singular_values.size(), 81);
}

TEST_F(BeamRealizationTest, OrderCapAndDmcModelOverload) {
  RealizationOptions o;
  o.max_order = 4;
  const Realization r = realize({{pair(1, 1)}}, kTs, o);
  EXPECT_EQ(r.order(), 4);
  EXPECT_EQ(r.integrator_states, 0);
  // Four states cannot hold four lightly damped modes and the hub-velocity pole of V_oc <- v_p:
  // the fit report must say so.
  EXPECT_GT(r.fit.worst_relative_error, 1e3 * kBeamFitTolerance);
  // The cap counts ERA states only; the integrator of theta <- v_m comes on top.
  const Realization capped = realize({{pair(0, 0)}}, kTs, o);
  EXPECT_EQ(capped.era_order(), 4);
  EXPECT_EQ(capped.order(), 5);

  CvSpec cv;
  cv.models = {pair(1, 1)};
  cv.prediction_horizon = 16;
  const DmcModel dm({cv}, {MvSpec{3, 1.0}});
  const Realization from_dm = realize(dm, kTs);
  const Realization direct = realize({{pair(1, 1)}}, kTs);
  EXPECT_EQ(from_dm.order(), direct.order());
  EXPECT_EQ(from_dm.fit.worst_relative_error, direct.fit.worst_relative_error);
}

TEST_F(BeamRealizationTest, CacheHitIsBitIdenticalAndMissesOnAnyDifference) {
  RealizationCache cache;
  const Realization direct = realize({{pair(0, 0)}}, kTs);
  const Realization first = cache.get({{pair(0, 0)}}, kTs);
  const Realization again = cache.get({{pair(0, 0)}}, kTs);
  EXPECT_EQ(cache.computed(), 1);
  // Exact equality: the cache stands in for a repeated realize() in a setup whose results are
  // diffed bit for bit (flexctl simulate --scheme all).
  for (const Realization* r : {&first, &again}) {
    EXPECT_EQ(r->A, direct.A);
    EXPECT_EQ(r->B, direct.B);
    EXPECT_EQ(r->C, direct.C);
    EXPECT_EQ(r->integrator_states, direct.integrator_states);
    EXPECT_EQ(r->hankel_singular_values, direct.hankel_singular_values);
  }
  // Different models, options or Ts each realise anew.
  static_cast<void>(cache.get({{pair(0, 0), pair(0, 1)}}, kTs));
  RealizationOptions o;
  o.max_order = 4;
  EXPECT_EQ(cache.get({{pair(0, 0)}}, kTs, o).era_order(), 4);
  static_cast<void>(cache.get({{pair(0, 0)}}, 2 * kTs));
  Eigen::VectorXd bumped = pair(0, 0).coefficients();
  bumped(kNm - 1) = std::nextafter(bumped(kNm - 1), 1e300);
  static_cast<void>(cache.get({{StepModel(bumped, true)}}, kTs));
  EXPECT_EQ(cache.computed(), 5);
}

TEST(RealizationTest, StepModelRoundTrip) {
  std::mt19937 rng{3};
  const Lti s = random_stable(rng, 2, 1, 1, 1);
  const Realization r = realize(step_models(s, 200, false), 0.02);
  const StepModel m = to_step_model(r, 0, 0, 200, false);
  const Eigen::MatrixXd truth = step_of(s, 0, 200);
  EXPECT_LT((m.coefficients() - truth.col(0)).cwiseAbs().maxCoeff(),
            kRandomFitTolerance * truth.cwiseAbs().maxCoeff());
  EXPECT_DOUBLE_EQ(r.ts_s, 0.02);
}

TEST(RealizationTest, RejectsBadInput) {
  const Eigen::VectorXd a = Eigen::VectorXd::LinSpaced(20, 0.1, 2.0);
  const StepModel m(a, false);
  const StepModel short_m(a.head(10), false);
  EXPECT_THROW((void)realize(std::vector<std::vector<StepModel>>{}, 0.01), std::invalid_argument);
  EXPECT_THROW((void)realize({{m, m}, {m}}, 0.01), std::invalid_argument);
  EXPECT_THROW((void)realize({{m, short_m}}, 0.01), std::invalid_argument);
  EXPECT_THROW((void)realize({{StepModel(a.head(4), false)}}, 0.01), std::invalid_argument);
  EXPECT_THROW((void)realize({{m}}, 0.0), std::invalid_argument);
  RealizationOptions o;
  o.relative_threshold = 0.0;
  EXPECT_THROW((void)realize({{m}}, 0.01, o), std::invalid_argument);
  o = RealizationOptions{};
  o.max_order = 0;
  EXPECT_THROW((void)realize({{m}}, 0.01, o), std::invalid_argument);
  o = RealizationOptions{};
  o.hankel_block_rows = -1;
  EXPECT_THROW((void)realize({{m}}, 0.01, o), std::invalid_argument);
  const Realization r = realize({{m}}, 0.01);
  EXPECT_THROW((void)step_response(r, 1, 0, 5), std::invalid_argument);
  EXPECT_THROW((void)step_response(r, 0, 0, -1), std::invalid_argument);
}

/// `models` with white noise of rms `sigma_h` added to every pulse coefficient, and the
/// standard deviation that gives each step coefficient (sigma_h sqrt(k): a_k sums k of them).
struct NoisyModels {
  std::vector<std::vector<StepModel>> models;
  std::vector<std::vector<Eigen::VectorXd>> sigma;
};

NoisyModels with_pulse_noise(const std::vector<std::vector<StepModel>>& clean, double sigma_h,
                             std::mt19937& rng) {
  std::normal_distribution<double> gauss(0.0, sigma_h);
  NoisyModels out;
  for (std::size_t i = 0; i < clean.size(); ++i) {
    out.models.emplace_back();
    out.sigma.emplace_back();
    for (const StepModel& s : clean[i]) {
      Eigen::VectorXd a = s.coefficients();
      Eigen::VectorXd sd(a.size());
      double walk = 0.0;
      for (Eigen::Index k = 0; k < a.size(); ++k) {
        walk += gauss(rng);
        a(k) += walk;
        sd(k) = sigma_h * std::sqrt(static_cast<double>(k + 1));
      }
      out.models.back().emplace_back(a, s.integrating());
      out.sigma.back().push_back(sd);
    }
  }
  return out;
}

// Pulse noise of 1e-4 against unit-order gains: the system's modes stand far above the noise
// floor, so the realisation that fits within the noise has the system's order, and its poles
// are those of the system to within what that noise moves them: up to 6.4e-3 in the z-plane
// over these seeds (the lightly damped pairs are the sensitive ones), so 1e-2.
constexpr double kPulseNoise = 1e-4;
constexpr double kNoisyPoleTolerance = 1e-2;

TEST(RealizationWithinNoise, ModelsOfAStableSystemWithTheirNoiseFitAtTheSystemsOrder) {
  std::mt19937 rng{11};
  for (int trial = 0; trial < 3; ++trial) {
    const Lti s = random_stable(rng, 3, 2, 2, 2);
    const NoisyModels noisy = with_pulse_noise(step_models(s, 400, false), kPulseNoise, rng);
    const NoiseRealization r = realize_within_noise(noisy.models, noisy.sigma, 0.01);
    ASSERT_TRUE(r.fits) << "trial " << trial << ": " << r.why;
    EXPECT_TRUE(r.why.empty());
    EXPECT_LE(r.floor_order, 8) << "trial " << trial;
    EXPECT_EQ(r.realization.order(), 8) << "trial " << trial;
    EXPECT_GT(r.noise_floor, 0.0);
    EXPECT_LE(r.misfit.maxCoeff(), NoiseRealizationOptions{}.max_mean_square);
    if (r.realization.order() == 8) expect_same_poles(r.realization.A, s.A, kNoisyPoleTolerance);
  }
}

TEST(RealizationWithinNoise, IntegratingModelsKeepTheirExactIntegrator) {
  std::mt19937 rng{5};
  const Lti s = with_integrator(random_stable(rng, 2, 1, 2, 2), 0.05);
  const NoisyModels noisy = with_pulse_noise(step_models(s, 400, true), kPulseNoise, rng);
  const NoiseRealization r = realize_within_noise(noisy.models, noisy.sigma, 0.01);
  ASSERT_TRUE(r.fits) << r.why;
  EXPECT_EQ(r.realization.integrator_states, 1);
}

TEST(RealizationWithinNoise, ANoiseClaimFarBelowTheRealOneFitsNothingAndSaysWhy) {
  std::mt19937 rng{3};
  const Lti s = random_stable(rng, 3, 2, 2, 2);
  NoisyModels noisy = with_pulse_noise(step_models(s, 400, false), kPulseNoise, rng);
  // A thousand times too confident: no realisation of up to 40 states reproduces white noise
  // to within a thousandth of its size.
  for (auto& row : noisy.sigma) {
    for (Eigen::VectorXd& sd : row) sd *= 1e-3;
  }
  const NoiseRealization r = realize_within_noise(noisy.models, noisy.sigma, 0.01);
  EXPECT_FALSE(r.fits);
  EXPECT_NE(r.why.find("fits within the noise"), std::string::npos) << r.why;
  EXPECT_NE(r.why.find("above the noise floor"), std::string::npos) << r.why;
}

TEST(RealizationWithinNoise, RejectsSigmaOfTheWrongShapeOrSign) {
  std::mt19937 rng{1};
  const Lti s = random_stable(rng, 1, 1, 1, 1);
  const NoisyModels noisy = with_pulse_noise(step_models(s, 100, false), kPulseNoise, rng);
  std::vector<std::vector<Eigen::VectorXd>> short_sigma = noisy.sigma;
  short_sigma[0][0].conservativeResize(50);
  EXPECT_THROW((void)realize_within_noise(noisy.models, short_sigma, 0.01), std::invalid_argument);
  std::vector<std::vector<Eigen::VectorXd>> negative = noisy.sigma;
  negative[0][0](3) = -1.0;
  EXPECT_THROW((void)realize_within_noise(noisy.models, negative, 0.01), std::invalid_argument);
}

}  // namespace
}  // namespace flexctl::mpc
