// Zero-order-hold discretisation: closed forms, consistency across sample times, energy.

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cmath>
#include <stdexcept>

#include "flexctl/hal/beam_model.hpp"
#include "hal/test_helpers.hpp"

namespace flexctl::hal {
namespace {

using testing::near_relative;
using testing::paper_plant;

// Pade scaling-and-squaring of a 2x2 or 3x3 exponential is good to a few ulps.
constexpr double kClosedFormTol = 1e-13;
// The brief: 1 ms and 10 ms responses agree at common instants to 1e-10 (round-off over 10^4
// products with |Ad| ~ 1 stays near 1e-13).
constexpr double kGridTol = 1e-10;
// The brief: energy kept to 1e-9 relative over 10 s of 1 ms steps.
constexpr double kEnergyTol = 1e-9;

TEST(DiscretiseZoh, DampedOscillatorMatchesClosedForm) {
  const double w = 7.0;
  const double z = 0.05;
  const double T = 0.013;
  Eigen::MatrixXd A(2, 2);
  A << 0.0, 1.0, -w * w, -2.0 * z * w;
  Eigen::MatrixXd B(2, 1);
  B << 0.0, 1.0;
  const ZohPlant zoh = discretise_zoh(A, B, T);
  const double wd = w * std::sqrt(1.0 - z * z);
  const double e = std::exp(-z * w * T);
  const double c = std::cos(wd * T);
  const double s = std::sin(wd * T);
  Eigen::MatrixXd Ad(2, 2);
  Ad << e * (c + z * w / wd * s), e * s / wd, -e * w * w / wd * s, e * (c - z * w / wd * s);
  Eigen::MatrixXd Bd(2, 1);
  // Step response of x'' + 2 z w x' + w^2 x = 1 from rest.
  Bd << (1.0 - e * (c + z * w / wd * s)) / (w * w), e * s / wd;
  EXPECT_TRUE(near_relative(zoh.Ad, Ad, kClosedFormTol));
  EXPECT_TRUE(near_relative(zoh.Bd, Bd, kClosedFormTol));
  EXPECT_EQ(zoh.dt_s, T);
}

// The rigid hub alone: A singular, A^-1 (e^AT - I) B does not exist; the augmented exponential
// still gives the exact hold.
TEST(DiscretiseZoh, SingularRigidBodyMatchesClosedForm) {
  const double b = 4.75;  // B_m / J [1/s]
  const double T = 0.01;
  Eigen::MatrixXd A(2, 2);
  A << 0.0, 1.0, 0.0, -b;
  Eigen::MatrixXd B(2, 1);
  B << 0.0, 1.0;
  const ZohPlant zoh = discretise_zoh(A, B, T);
  const double e = std::exp(-b * T);
  Eigen::MatrixXd Ad(2, 2);
  Ad << 1.0, (1.0 - e) / b, 0.0, e;
  Eigen::MatrixXd Bd(2, 1);
  Bd << (T - (1.0 - e) / b) / b, (1.0 - e) / b;
  EXPECT_TRUE(near_relative(zoh.Ad, Ad, kClosedFormTol));
  EXPECT_TRUE(near_relative(zoh.Bd, Bd, kClosedFormTol));

  A.setZero();
  A(0, 1) = 1.0;  // double integrator
  const ZohPlant dbl = discretise_zoh(A, B, T);
  EXPECT_NEAR(dbl.Bd(0, 0), T * T / 2.0, 1e-18);
  EXPECT_NEAR(dbl.Bd(1, 0), T, 1e-17);
  EXPECT_NEAR(dbl.Ad(0, 1), T, 1e-17);
}

TEST(DiscretiseZoh, RejectsBadArguments) {
  const Eigen::MatrixXd A = Eigen::MatrixXd::Zero(2, 2);
  const Eigen::MatrixXd B = Eigen::MatrixXd::Zero(2, 1);
  EXPECT_THROW((void)discretise_zoh(A, B, 0.0), std::invalid_argument);
  EXPECT_THROW((void)discretise_zoh(A, B, -1e-3), std::invalid_argument);
  EXPECT_THROW((void)discretise_zoh(A, Eigen::MatrixXd::Zero(3, 1), 1e-3), std::invalid_argument);
  EXPECT_THROW((void)discretise_zoh(Eigen::MatrixXd::Zero(2, 3), B, 1e-3), std::invalid_argument);
}

// Exact hold: ten 1 ms steps of a held step input are one 10 ms step.
TEST(StepResponses, OneAndTenMillisecondGridsAgreeAtCommonInstants) {
  const BeamModel model(paper_plant());
  for (const PlantInput in : {kMotorInput, kPztInput}) {
    const Eigen::MatrixXd fine = step_responses(model, in, 0.001, 10000);
    const Eigen::MatrixXd coarse = step_responses(model, in, 0.01, 1000);
    Eigen::MatrixXd picked(1000, 2);
    for (int k = 0; k < 1000; ++k) picked.row(k) = fine.row(10 * k + 9);
    for (int c = 0; c < 2; ++c) {
      EXPECT_TRUE(near_relative(picked.col(c), coarse.col(c), kGridTol))
          << "input " << in << " output " << c;
    }
  }
  EXPECT_EQ(step_responses(model, kMotorInput, 0.01, 0).rows(), 0);
  EXPECT_THROW((void)step_responses(model, kMotorInput, 0.01, -1), std::invalid_argument);
}

// Undamped, unforced: x' [K 0; 0 M] x / 2 is invariant; the exact exponential keeps it.
TEST(StepResponses, UndampedPlantKeepsItsEnergy) {
  PlantParams p = paper_plant();
  p.modal_damping = 0.0;
  p.hub.viscous_friction_nm_s_per_rad = 0.0;
  const BeamModel model(p);
  const Eigen::Index n = model.mass().rows();
  Eigen::MatrixXd E = Eigen::MatrixXd::Zero(2 * n, 2 * n);
  E.topLeftCorner(n, n) = model.stiffness();
  E.bottomRightCorner(n, n) = model.mass();
  const ZohPlant zoh = discretise_zoh(model.A(), model.B(), 0.001);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(2 * n);
  x(1) = 2e-3;      // q_1
  x(3) = -1e-4;     // q_3
  x(n) = 0.3;       // theta' (rigid rotation carries energy too)
  x(n + 2) = 0.05;  // q_2'
  const double e0 = 0.5 * x.dot(E * x);
  double worst = 0.0;
  Eigen::VectorXd next(2 * n);
  for (int k = 0; k < 10000; ++k) {
    next.noalias() = zoh.Ad * x;
    x.swap(next);
    worst = std::max(worst, std::abs(0.5 * x.dot(E * x) / e0 - 1.0));
  }
  EXPECT_LT(worst, kEnergyTol);
  // Not trivially constant: the state did move (theta advanced ~3 rad).
  EXPECT_GT(std::abs(x(0)), 1.0);
}

}  // namespace
}  // namespace flexctl::hal
