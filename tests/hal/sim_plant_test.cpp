// SimPlant: the exact linear path, the RK4 path for the gear nonlinearities, the disturbance.

#include "flexctl/hal/sim_plant.hpp"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>

#include "hal/test_helpers.hpp"
#include "support/alloc_counter.hpp"

namespace flexctl::hal {
namespace {

using testing::near_relative;
using testing::paper_plant;

// Same arithmetic up to summation order: round-off only.
constexpr double kSameMathTol = 1e-12;
// ZOH at 1 ms propagated vs ZOH at 10 ms (see zoh_test).
constexpr double kGridTol = 1e-10;

// A held input sequence: a new random pair every 10 sub-steps (one controller period).
struct InputSequence {
  explicit InputSequence(unsigned seed) : rng(seed) {}
  void next(double& vm, double& vp) {
    if (k++ % 10 == 0) {
      vm_ = motor(rng);
      vp_ = pzt(rng);
    }
    vm = vm_;
    vp = vp_;
  }
  std::mt19937 rng;
  std::uniform_real_distribution<double> motor{-5.0, 5.0};
  std::uniform_real_distribution<double> pzt{-200.0, 200.0};
  int k = 0;
  double vm_ = 0.0;
  double vp_ = 0.0;
};

TEST(SimPlant, LinearPathEqualsZohPropagation) {
  const BeamModel model(paper_plant());
  SimPlant plant(model, SimParams{});
  ASSERT_FALSE(plant.nonlinear());
  const ZohPlant z = discretise_zoh(model.A(), model.B(), 1e-3);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(model.n_states());
  InputSequence in(42);
  Eigen::MatrixXd ours(3000, 2);
  Eigen::MatrixXd ref(3000, 2);
  for (int k = 0; k < 3000; ++k) {
    double vm = 0.0;
    double vp = 0.0;
    in.next(vm, vp);
    plant.step(vm, vp);
    x = z.Ad * x + z.Bd * Eigen::Vector2d(vm, vp);
    ours.row(k) << plant.theta_rad(), plant.tip_m();
    ref.row(k) << x(0), model.tip_row().dot(x);
  }
  EXPECT_TRUE(near_relative(ours.col(0), ref.col(0), kSameMathTol));
  EXPECT_TRUE(near_relative(ours.col(1), ref.col(1), kSameMathTol));
  EXPECT_NEAR(plant.t_s(), 3.0, 1e-12);
  EXPECT_EQ(plant.steps(), 3000u);
}

TEST(SimPlant, UnitStepOnTheSubGridMatchesStepResponses) {
  const BeamModel model(paper_plant());
  SimPlant plant(model, SimParams{});
  const Eigen::MatrixXd y = step_responses(model, kMotorInput, 0.01, 300);
  Eigen::MatrixXd ours(300, 2);
  for (int k = 0; k < 3000; ++k) {
    plant.step(1.0, 0.0);
    if (k % 10 == 9) ours.row(k / 10) << plant.v_theta_v(), plant.v_vib_v();
  }
  EXPECT_TRUE(near_relative(ours.col(0), y.col(0), kGridTol));
  EXPECT_TRUE(near_relative(ours.col(1), y.col(1), kGridTol));
  EXPECT_DOUBLE_EQ(plant.truth().v_m_v, 1.0);
  plant.reset();
  EXPECT_EQ(plant.theta_rad(), 0.0);
  EXPECT_EQ(plant.t_s(), 0.0);
}

// Runs `steps` sub-steps of the random input sequence; returns [theta, tip] per sub-step.
Eigen::MatrixXd run(SimPlant& plant, int steps) {
  InputSequence in(7);
  Eigen::MatrixXd out(steps, 2);
  for (int k = 0; k < steps; ++k) {
    double vm = 0.0;
    double vp = 0.0;
    in.next(vm, vp);
    plant.step(vm, vp);
    out.row(k) << plant.theta_rad(), plant.tip_m();
  }
  return out;
}

// The RK4 path with no backlash and no friction is the same linear plant: it must match the
// exact ZOH to the integrator's accuracy, and halving the step must cut the error by ~2^4.
TEST(SimPlant, Rk4PathWithoutNonlinearityMatchesTheExactPathToFourthOrder) {
  PlantParams p = paper_plant();
  const BeamModel model(p);
  SimPlant exact(model, SimParams{});
  SimPlant rk4(model, SimParams{}, SimPlantOptions{PlantIntegrator::kRk4, 0});
  ASSERT_TRUE(rk4.nonlinear());
  const int s = rk4.rk4_steps_per_substep();
  SimPlant rk4_half(model, SimParams{}, SimPlantOptions{PlantIntegrator::kRk4, 2 * s});
  const int n = 3000;
  const Eigen::MatrixXd ye = run(exact, n);
  const Eigen::MatrixXd y1 = run(rk4, n);
  const Eigen::MatrixXd y2 = run(rk4_half, n);
  for (int c = 0; c < 2; ++c) {
    const double scale = ye.col(c).cwiseAbs().maxCoeff();
    const double e1 = (y1.col(c) - ye.col(c)).cwiseAbs().maxCoeff() / scale;
    const double e2 = (y2.col(c) - ye.col(c)).cwiseAbs().maxCoeff() / scale;
    std::printf("output %d: rk4 steps %d error %.3e, %d steps error %.3e, ratio %.2f\n", c, s, e1,
                2 * s, e2, e1 / e2);
    // h rho <= 0.25: phase error (h rho)^4 / 120 ~ 3e-5 per radian on the fastest mode, which
    // its 1 % damping forgets after ~1 / zeta radians: ~2e-5 of the tip (measured), 1e-4 here.
    EXPECT_LT(e1, 1e-4);
    // Fourth order: 2^4 = 16, with slack for the pre-asymptotic range.
    EXPECT_GT(e1 / e2, 12.0);
    EXPECT_LT(e1 / e2, 20.0);
  }
}

TEST(SimPlant, CoulombFrictionHoldsTheHubBelowTheFrictionTorque) {
  PlantParams p = paper_plant();
  p.gear.coulomb_friction_nm = 0.2;
  const BeamModel model(p);
  SimPlant plant(model, SimParams{});
  ASSERT_TRUE(plant.nonlinear());
  const double ku = p.hub.torque_constant_nm_per_v;
  // Half the friction torque for 2 s: stuck, up to the regularisation's creep
  // w_s atanh(1/2) = 0.55e-4 rad/s.
  const double v_below = 0.5 * p.gear.coulomb_friction_nm / ku;
  for (int k = 0; k < 2000; ++k) plant.step(v_below, 0.0);
  const double creep_bound = 2.0 * SimPlant::kFrictionVelocityRadPerS * std::atanh(0.5) * 1.1;
  EXPECT_LT(std::abs(plant.theta_rad()), creep_bound);
  // Without friction the same voltage would have turned the hub ~0.2 rad.
  SimPlant free_plant(BeamModel(paper_plant()), SimParams{});
  for (int k = 0; k < 2000; ++k) free_plant.step(v_below, 0.0);
  EXPECT_GT(free_plant.theta_rad(), 1000.0 * creep_bound);
  // Twice the friction torque: it slips, and the late slope is (k_u v - F_c) / B_m.
  plant.reset();
  const double v_above = 2.0 * p.gear.coulomb_friction_nm / ku;
  for (int k = 0; k < 20000; ++k) plant.step(v_above, 0.0);
  const double slope =
      (ku * v_above - p.gear.coulomb_friction_nm) / p.hub.viscous_friction_nm_s_per_rad;
  EXPECT_NEAR(plant.theta_rate_rad_s() / slope, 1.0, 1e-6);
}

TEST(SimPlant, BacklashLetsTheMotorMoveBeforeTheHub) {
  PlantParams p = paper_plant();
  p.gear.backlash_rad = 0.02;
  const BeamModel model(p);
  SimPlant plant(model, SimParams{});
  ASSERT_TRUE(plant.nonlinear());
  double hub_when_engaged = 1.0;
  int engaged_step = -1;
  for (int k = 0; k < 3000; ++k) {
    plant.step(2.0, 0.0);
    if (engaged_step < 0 && plant.motor_angle_rad() - plant.theta_rad() >= 0.01) {
      engaged_step = k;
      hub_when_engaged = plant.theta_rad();
    }
  }
  ASSERT_GE(engaged_step, 1) << "the motor never crossed the dead band";
  // The motor crossed half the gap (0.01 rad) while the hub had not moved at all.
  // (the contact sub-step itself moves it by ~1e-8 rad).
  EXPECT_LT(std::abs(hub_when_engaged), 1e-6);
  EXPECT_GT(plant.motor_angle_rad(), 0.01);
  EXPECT_GT(plant.theta_rad(), 0.05);  // and then the gear drove the hub
  // Same total inertia and friction once engaged: the ramp follows the linear model's slope.
  SimPlant linear(BeamModel(paper_plant()), SimParams{});
  for (int k = 0; k < 3000; ++k) linear.step(2.0, 0.0);
  EXPECT_NEAR(plant.theta_rate_rad_s() / linear.theta_rate_rad_s(), 1.0, 0.05);
}

TEST(SimPlant, MotorDisturbanceIsAddedFromItsStartTime) {
  const BeamModel model(paper_plant());
  SimParams sim;
  sim.motor_disturbance_v = 0.75;
  sim.motor_disturbance_start_s = 0.5;
  SimPlant plant(model, sim);
  for (int k = 0; k < 500; ++k) {
    plant.step(0.0, 0.0);
    ASSERT_EQ(plant.applied_motor_v(), 0.0) << k;
  }
  EXPECT_EQ(plant.theta_rad(), 0.0);
  plant.step(0.25, 0.0);  // the sub-step starting at 0.5 s
  EXPECT_EQ(plant.applied_motor_v(), 1.0);
  EXPECT_GT(plant.theta_rad(), 0.0);
}

// Drives `sequential` with step() and truth(), `lifted` with step_period, through `periods`
// periods of 10 sub-steps with random held inputs; returns the largest difference of theta
// and of w(L) relative to their peaks, and checks what must agree exactly (times, inputs).
std::array<double, 2> lifted_vs_sequential(SimPlant& sequential, SimPlant& lifted, int periods,
                                           unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> motor(-5.0, 5.0);
  std::uniform_real_distribution<double> pzt(-200.0, 200.0);
  std::array<PlantTruth, 10> out{};
  double theta_peak = 0.0, tip_peak = 0.0, theta_diff = 0.0, tip_diff = 0.0;
  for (int period = 0; period < periods; ++period) {
    const double vm = motor(rng);
    const double vp = pzt(rng);
    lifted.step_period(vm, vp, out);
    for (std::size_t j = 0; j < out.size(); ++j) {
      sequential.step(vm, vp);
      const PlantTruth ref = sequential.truth();
      EXPECT_EQ(out[j].t_s, ref.t_s);
      EXPECT_EQ(out[j].v_m_v, ref.v_m_v);
      EXPECT_EQ(out[j].v_p_v, ref.v_p_v);
      theta_peak = std::max(theta_peak, std::abs(ref.theta_rad));
      tip_peak = std::max(tip_peak, std::abs(ref.tip_m));
      theta_diff = std::max(theta_diff, std::abs(out[j].theta_rad - ref.theta_rad));
      tip_diff = std::max(tip_diff, std::abs(out[j].tip_m - ref.tip_m));
    }
  }
  EXPECT_EQ(lifted.steps(), sequential.steps());
  EXPECT_EQ(lifted.theta_rad(), out.back().theta_rad);  // the state is the last sub-step's
  return {theta_diff / theta_peak, tip_diff / tip_peak};
}

// The lifted period is n sub-steps in one step: Ad^j and S_j are products of the sub-step's
// own matrices, so over 20 s it agrees with sub-stepping to round-off, which a plant with an
// integrator (the hub angle) accumulates at most linearly: 1.3e-14 relative was measured over
// 2000 periods; the bound leaves two orders of magnitude for other compilers and CPUs.
constexpr double kLiftedTol = 1e-12;

TEST(SimPlant, LiftedPeriodEqualsItsSubSteps) {
  const BeamModel model(paper_plant());
  SimPlant sequential(model, SimParams{});
  SimPlant lifted(model, SimParams{});
  lifted.prepare_period(10);
  const auto rel = lifted_vs_sequential(sequential, lifted, 2000, 11);
  std::printf("lifted vs sub-steps over 20 s: theta %.3g, tip %.3g relative\n", rel[0], rel[1]);
  EXPECT_LT(rel[0], kLiftedTol);
  EXPECT_LT(rel[1], kLiftedTol);
  EXPECT_TRUE(near_relative(lifted.state(), sequential.state(), kLiftedTol));
}

// Where the lift does not apply, step_period is exactly the sub-steps: on the nonlinear path,
// for a count other than the prepared one, and in the period in which the motor disturbance
// starts (it applies from a sub-step, not from a period).
TEST(SimPlant, StepPeriodFallsBackToSubStepsWhereTheLiftDoesNotApply) {
  PlantParams p = paper_plant();
  p.gear.backlash_rad = 0.01;
  const BeamModel gear_model(p);
  SimPlant gear_seq(gear_model, SimParams{});
  SimPlant gear_lift(gear_model, SimParams{});
  gear_lift.prepare_period(10);
  ASSERT_TRUE(gear_lift.nonlinear());
  const auto gear = lifted_vs_sequential(gear_seq, gear_lift, 300, 5);
  EXPECT_EQ(gear[0], 0.0);
  EXPECT_EQ(gear[1], 0.0);

  const BeamModel model(paper_plant());
  SimPlant other_seq(model, SimParams{});
  SimPlant other_lift(model, SimParams{});
  other_lift.prepare_period(5);  // prepared for 5, driven with 10
  const auto other = lifted_vs_sequential(other_seq, other_lift, 300, 6);
  EXPECT_EQ(other[0], 0.0);
  EXPECT_EQ(other[1], 0.0);

  SimParams sim;
  sim.motor_disturbance_v = 0.75;
  sim.motor_disturbance_start_s = 0.505;  // sub-step 505, inside period 50
  SimPlant dist_seq(model, sim);
  SimPlant dist_lift(model, sim);
  dist_lift.prepare_period(10);
  std::array<PlantTruth, 10> out{};
  for (int period = 0; period < 50; ++period) dist_lift.step_period(0.0, 0.0, out);
  for (int k = 0; k < 500; ++k) dist_seq.step(0.0, 0.0);
  dist_lift.step_period(0.0, 0.0, out);
  for (std::size_t j = 0; j < out.size(); ++j) {
    dist_seq.step(0.0, 0.0);
    EXPECT_EQ(out[j].v_m_v, j < 5 ? 0.0 : 0.75) << j;
    EXPECT_EQ(out[j].theta_rad, dist_seq.theta_rad()) << j;
  }
  // Afterwards every period is disturbed throughout: lifted again, with the disturbance.
  dist_lift.step_period(0.0, 0.0, out);
  EXPECT_EQ(out.front().v_m_v, 0.75);
  EXPECT_GT(out.back().theta_rad, out.front().theta_rad);

  EXPECT_THROW(other_lift.prepare_period(0), std::invalid_argument);
  EXPECT_THROW(other_lift.prepare_period(SimPlant::kMaxLiftedSubsteps + 1), std::invalid_argument);
}

TEST(SimPlant, StepIsAllocationFreeOnBothPaths) {
  ASSERT_TRUE(flexctl::test::allocation_counter_works());
  PlantParams p = paper_plant();
  const BeamModel linear_model(p);
  p.gear.backlash_rad = 0.01;
  p.gear.coulomb_friction_nm = 0.05;
  const BeamModel nonlinear_model(p);
  SimPlant a(linear_model, SimParams{});
  SimPlant b(nonlinear_model, SimParams{});
  ASSERT_TRUE(b.nonlinear());
  a.prepare_period(10);
  b.prepare_period(10);
  std::array<PlantTruth, 10> out{};
  const flexctl::test::AllocationCounter counter;
  for (int k = 0; k < 10000; ++k) {
    a.step(1.0, 10.0);
    b.step(1.0, 10.0);
    if (k % 10 == 0) {
      a.step_period(1.0, 10.0, out);
      b.step_period(1.0, 10.0, out);
    }
  }
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_TRUE(std::isfinite(b.theta_rad()));
}

TEST(SimPlant, RejectsBadSettings) {
  const BeamModel model(paper_plant());
  SimParams sim;
  sim.substep_ms = 0.0;
  EXPECT_THROW(SimPlant(model, sim), std::invalid_argument);
  sim = SimParams{};
  sim.motor_disturbance_start_s = -1.0;
  EXPECT_THROW(SimPlant(model, sim), std::invalid_argument);
  SimPlant plant(model, SimParams{});
  EXPECT_THROW(plant.set_state(Eigen::VectorXd::Zero(3)), std::invalid_argument);
}

}  // namespace
}  // namespace flexctl::hal
