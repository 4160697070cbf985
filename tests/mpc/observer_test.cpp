// Disturbance observer on the realisation of the MC / MP motor controller's step models
// (V_theta, V_oc <- v_m of the paper-simulation beam): convergence to the exact future effect of
// a constant input disturbance, noise behaviour against the stationary error covariance, the
// DARE against the plain Riccati iteration, observability handling and the real-time contract.

#include "flexctl/mpc/observer.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include "flexctl/hal/beam_model.hpp"
#include "flexctl/mpc/dmc.hpp"
#include "support/alloc_counter.hpp"

namespace flexctl::mpc {
namespace {

constexpr double kTs = 0.01;
constexpr Eigen::Index kNm = 3000;
constexpr int kHorizon = 16;  // the paper-simulation P for V_oc, the longer of the two
constexpr double kW = 0.5;    // constant motor-side disturbance of the notes' test [V]

/// Realisations of the beam's step models shared by the tests (built once: ~0.1 s).
class ObserverTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const hal::BeamModel beam{hal::PlantParams{}};
    const Eigen::MatrixXd sm = hal::step_responses(beam, hal::kMotorInput, kTs, kNm);
    motor_ = new Realization(realize({{StepModel(sm.col(hal::kThetaOutput), true)},
                                      {StepModel(sm.col(hal::kVibrationOutput), false)}},
                                     kTs));
    vib_only_ = new Realization(realize({{StepModel(sm.col(hal::kVibrationOutput), false)}}, kTs));
  }
  static void TearDownTestSuite() {
    delete motor_;
    delete vib_only_;
  }

  /// Runs the observer against the realisation itself driven by a constant w on v_m, with
  /// Gaussian sensor noise of std `noise` on every CV. Returns the estimates of w per sample.
  static std::vector<double> run(DisturbanceObserver& obs, int samples, double noise,
                                 Eigen::VectorXd& z_true) {
    std::mt19937 rng{42};
    std::normal_distribution<double> gauss(0.0, 1.0);
    const Realization& r = *motor_;
    z_true = Eigen::VectorXd::Zero(r.order());
    std::vector<double> w_hat;
    obs.reset();
    for (int t = 0; t < samples; ++t) {
      Eigen::VectorXd y = r.C * z_true;
      for (Eigen::Index i = 0; i < y.size(); ++i) y(i) += noise * gauss(rng);
      EXPECT_TRUE(obs.update(y));
      w_hat.push_back(obs.disturbance());
      if (t + 1 < samples) {
        obs.advance();
        z_true = r.A * z_true + r.B.col(0) * kW;
      }
    }
    return w_hat;
  }

  static Realization* motor_;
  static Realization* vib_only_;
};
Realization* ObserverTest::motor_ = nullptr;
Realization* ObserverTest::vib_only_ = nullptr;

// Noise-free convergence: the slowest estimator poles (the 10 and 27 Hz modes the filter
// barely moves, |p| = 0.9933) shrink any error by 2e-12 over 40 s; rounding is below 1e-12.
constexpr double kExactTolerance = 1e-9;
constexpr int kConvergedSamples = 4000;

TEST_F(ObserverTest, CorrectionConvergesToTheExactFutureEffectOfAConstantInputDisturbance) {
  DisturbanceObserver obs(*motor_, kHorizon);
  ASSERT_TRUE(obs.has_disturbance());
  Eigen::VectorXd z;
  const std::vector<double> w_hat = run(obs, kConvergedSamples, 0.0, z);
  EXPECT_NEAR(w_hat.back(), kW, kExactTolerance * kW);

  // The true future deviation with w held: r(t+k) = C (A^k z + Gamma_k B_m w).
  Eigen::VectorXd zk = z;
  double ref = 0.0;
  for (int k = 1; k <= kHorizon; ++k) {
    zk = motor_->A * zk + motor_->B.col(0) * kW;
    const Eigen::VectorXd rk = motor_->C * zk;
    ref = std::max(ref, rk.cwiseAbs().maxCoeff());
    for (int i = 0; i < 2; ++i) {
      EXPECT_NEAR(obs.correction(i, k), rk(i), kExactTolerance * ref) << "CV " << i << " k " << k;
    }
  }
  EXPECT_NEAR(obs.correction(0, 0), (motor_->C * z)(0), kExactTolerance * ref);
  // On the integrating angle the correction is a ramp: each step adds w times the final slope
  // k_theta k_u / Bm Ts of the theta <- v_m step model.
  const hal::PlantParams pp{};
  const double slope = pp.potentiometer.gain_v_per_rad * pp.hub.torque_constant_nm_per_v /
                       pp.hub.viscous_friction_nm_s_per_rad * kTs;
  for (int k = 1; k <= kHorizon; ++k) {
    EXPECT_NEAR(obs.correction(0, k) - obs.correction(0, k - 1), kW * slope, 1e-6 * kW * slope);
  }
}

TEST_F(ObserverTest, NoisyEstimateOfWStaysWithinTheStationaryErrorBound) {
  const double noise = kDefaultSensorNoiseV;
  DisturbanceObserver obs(*motor_, kHorizon);
  // Stationary covariance of the filtered error under measurement noise alone:
  // e(t+1) = (I - M C) Aa e(t) - M v(t+1), Sigma = Phi Sigma Phi^T + M R M^T.
  const Eigen::MatrixXd& M = obs.gain();
  const Eigen::MatrixXd Phi =
      (Eigen::MatrixXd::Identity(M.rows(), M.rows()) - M * obs.augmented_c()) * obs.augmented_a();
  const Eigen::MatrixXd MRM = noise * noise * M * M.transpose();
  Eigen::MatrixXd Sigma = MRM;
  Eigen::MatrixXd Phik = Phi;
  for (int doubling = 0; doubling < 40; ++doubling) {  // Smith doubling: 2^40 terms
    Sigma += Phik * Sigma * Phik.transpose();
    Phik = Phik * Phik;
  }
  const double sigma_w = std::sqrt(Sigma(Sigma.rows() - 1, Sigma.cols() - 1));
  // The filter assumes the default 0.5 mV plus quantisation, the plant gets 0.5 mV: the spread
  // of w_hat is about 1.5 % of a 0.5 V disturbance.
  EXPECT_GT(sigma_w, 0.005);
  EXPECT_LT(sigma_w, 0.012);

  Eigen::VectorXd z;
  const std::vector<double> w_hat = run(obs, 3000, noise, z);
  // From 10 s on the transient (estimator poles 0.980, 50 samples) is gone: every sample lies
  // within 5 sigma_w of w, and the empirical spread matches sigma_w.
  double mean = 0.0;
  double var = 0.0;
  const int from = 1000;
  const auto count = static_cast<double>(w_hat.size() - from);
  for (std::size_t t = from; t < w_hat.size(); ++t) {
    EXPECT_NEAR(w_hat[t], kW, 5.0 * sigma_w) << "sample " << t;
    mean += w_hat[t] / count;
  }
  for (std::size_t t = from; t < w_hat.size(); ++t)
    var += (w_hat[t] - mean) * (w_hat[t] - mean) / count;
  // 2000 correlated samples (time constant ~50): the spread estimate is good to ~20 %.
  EXPECT_NEAR(std::sqrt(var), sigma_w, 0.3 * sigma_w);
  EXPECT_NEAR(mean, kW, 2.0 * sigma_w);
}

TEST_F(ObserverTest, DareMatchesThePlainRiccatiIterationAndTheEstimatorIsStable) {
  ObserverParams params;
  DisturbanceObserver obs(*motor_, kHorizon, params);
  const Eigen::MatrixXd& A = obs.augmented_a();
  const Eigen::MatrixXd& C = obs.augmented_c();
  const Eigen::Index n = motor_->order();
  Eigen::MatrixXd Q = Eigen::MatrixXd::Zero(n + 1, n + 1);
  Q.topLeftCorner(n, n) =
      params.input_noise_v * params.input_noise_v * motor_->B * motor_->B.transpose();
  Q(n, n) = params.disturbance_noise_v * params.disturbance_noise_v;
  const double rv = std::pow(measurement_noise_v(kDefaultSensorNoiseV, kDefaultAdcLsbV), 2);
  const Eigen::MatrixXd R = rv * Eigen::MatrixXd::Identity(2, 2);
  // Independent solution: the Riccati difference equation from P = Q, iterated to convergence.
  Eigen::MatrixXd P = Q;
  for (int it = 0; it < 10000; ++it) {
    const Eigen::MatrixXd S = C * P * C.transpose() + R;
    const Eigen::MatrixXd K = A * P * C.transpose() * S.inverse();
    P = A * P * A.transpose() - K * C * P * A.transpose() + Q;
    P = 0.5 * (P + P.transpose()).eval();
  }
  // The difference equation converges as the squared estimator radius, 0.9933^(2 it): 10000
  // steps take it to rounding.
  EXPECT_LT((P - obs.covariance()).norm(), 1e-8 * P.norm());
  const Eigen::MatrixXd S = C * P * C.transpose() + R;
  const Eigen::MatrixXd M = P * C.transpose() * S.inverse();
  EXPECT_LT((M - obs.gain()).norm(), 1e-7 * M.norm());

  const Eigen::MatrixXd E = A - A * obs.gain() * C;
  const double radius =
      Eigen::EigenSolver<Eigen::MatrixXd>(E, false).eigenvalues().cwiseAbs().maxCoeff();
  EXPECT_NEAR(radius, obs.estimator_spectral_radius(), 1e-12);
  EXPECT_LT(radius, 1.0);
  // Doubling needs a handful of steps where the difference equation needs thousands.
  EXPECT_LE(obs.dare_iterations(), 30);
}

TEST_F(ObserverTest, UnobservableDisturbanceIsDroppedOrRefused) {
  // V_oc <- v_m alone: a constant torque leaves the beam unbent in steady state (zero DC gain),
  // so the disturbance state is invisible (PBH rank loss at z = 1).
  const DisturbanceObserver dropped(*vib_only_, kHorizon);
  EXPECT_FALSE(dropped.has_disturbance());
  EXPECT_EQ(dropped.gain().rows(), vib_only_->order());
  EXPECT_EQ(dropped.disturbance(), 0.0);
  ObserverParams strict;
  strict.require_disturbance = true;
  EXPECT_THROW(DisturbanceObserver(*vib_only_, kHorizon, strict), std::invalid_argument);
  // The integrating angle makes it observable.
  EXPECT_NO_THROW(DisturbanceObserver(*motor_, kHorizon, strict));
  ObserverParams none;
  none.disturbance_mv = -1;
  const DisturbanceObserver plain(*motor_, kHorizon, none);
  EXPECT_FALSE(plain.has_disturbance());
}

TEST_F(ObserverTest, RejectsBadSetup) {
  ObserverParams p;
  p.sensor_noise_v = {1e-3};  // two CVs
  EXPECT_THROW(DisturbanceObserver(*motor_, kHorizon, p), std::invalid_argument);
  p = ObserverParams{};
  p.sensor_noise_v = {0.0, 0.0};
  p.adc_lsb_v = 0.0;
  EXPECT_THROW(DisturbanceObserver(*motor_, kHorizon, p), std::invalid_argument);
  p = ObserverParams{};
  p.disturbance_mv = 1;
  EXPECT_THROW(DisturbanceObserver(*motor_, kHorizon, p), std::invalid_argument);
  p = ObserverParams{};
  p.disturbance_noise_v = -1.0;
  EXPECT_THROW(DisturbanceObserver(*motor_, kHorizon, p), std::invalid_argument);
  EXPECT_THROW(DisturbanceObserver(*motor_, 0), std::invalid_argument);
  // No process noise at all: the integrator and w are never excited, so no stabilising filter
  // exists (the gain on the pole at 1 would be zero).
  p = ObserverParams{};
  p.disturbance_noise_v = 0.0;
  p.input_noise_v = 0.0;
  EXPECT_THROW(DisturbanceObserver(*motor_, kHorizon, p), std::invalid_argument);
}

TEST_F(ObserverTest, PerSampleCallsAreAllocationFreeAndRejectNonFiniteInput) {
  ASSERT_TRUE(test::allocation_counter_works());
  DisturbanceObserver obs(*motor_, kHorizon);
  Eigen::VectorXd r = Eigen::VectorXd::Constant(2, 1e-3);
  double sink = 0.0;
  {
    test::AllocationCounter counter;
    for (int t = 0; t < 5000; ++t) {
      (void)obs.update(r);
      for (int k = 0; k <= kHorizon; ++k) sink += obs.correction(0, k) + obs.correction(1, k);
      obs.advance();
    }
    obs.reset();
    EXPECT_EQ(counter.count(), 0u);
  }
  EXPECT_TRUE(std::isfinite(sink));
  (void)obs.update(r);
  const Eigen::VectorXd before = obs.deviation_state();
  const double w_before = obs.disturbance();
  r(1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(obs.update(r));
  EXPECT_EQ(obs.deviation_state(), before);
  EXPECT_EQ(obs.disturbance(), w_before);
  EXPECT_TRUE(std::isnan(obs.correction(2, 0)));
  EXPECT_TRUE(std::isnan(obs.correction(0, kHorizon + 1)));
}

}  // namespace
}  // namespace flexctl::mpc

namespace flexctl::mpc {
namespace {

// The controller's observed-CV map is checked at setup: misuse is an exception, never a
// silently ignored CV.
TEST(DmcObserverCorrection, RejectsAMapThatDoesNotFitTheControllerOrTheObserver) {
  const hal::BeamModel beam{hal::PlantParams{}};
  const Eigen::MatrixXd sm = hal::step_responses(beam, hal::kMotorInput, kTs, kNm);
  const StepModel theta(sm.col(hal::kThetaOutput), true);
  const StepModel vib(sm.col(hal::kVibrationOutput), false);
  CvSpec cv_theta{{theta}, 10, 1.0, 0.9, PdtShape::kFirstOrder};
  CvSpec cv_vib{{vib}, 16, 1.0, 0.0, PdtShape::kFirstOrder};
  const DmcModel model({cv_theta, cv_vib}, {MvSpec{2, 1e-3}});
  DisturbanceObserver obs(realize({{theta}}, kTs), 10);
  EXPECT_NO_THROW(DmcController(model, obs, {0, -1}));
  EXPECT_THROW(DmcController(model, obs, {0}), std::invalid_argument);       // too short
  EXPECT_THROW(DmcController(model, obs, {-1, -1}), std::invalid_argument);  // output unused
  EXPECT_THROW(DmcController(model, obs, {0, 0}), std::invalid_argument);    // used twice
  EXPECT_THROW(DmcController(model, obs, {1, -1}), std::invalid_argument);   // out of range
  EXPECT_THROW(DmcController(model, obs, {-1, 0}), std::invalid_argument);   // horizon 10 < 16
}

}  // namespace
}  // namespace flexctl::mpc
