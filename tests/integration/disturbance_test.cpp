// Offset-free tracking under a motor-side input disturbance on the simulated lab rig (issue 5):
// the observer correction holds the integrating angle where the paper's bias cannot.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>

#include "flexctl/app/setup.hpp"
#include "flexctl/app/simulate.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/hal/beam_model.hpp"

namespace flexctl {
namespace {

constexpr mpc::SchemeKind kAllSchemes[] = {mpc::SchemeKind::kNC, mpc::SchemeKind::kMC,
                                           mpc::SchemeKind::kPC, mpc::SchemeKind::kMP,
                                           mpc::SchemeKind::kMIMO};

class Disturbance : public ::testing::Test {
 protected:
  void SetUp() override { load("lab-rig"); }
  void load(const std::string& preset) {
    config::LoadRequest req;
    req.preset = preset;
    cfg_ = config::load(req);
    plant_ = std::make_unique<hal::BeamModel>(cfg_.plant);
    models_ = app::exact_step_models(*plant_, app::period_s(cfg_), app::model_length_samples(cfg_));
  }
  /// A 30 s run of scheme k with correction c and `disturbance_v` at the motor from t = 10 s.
  app::SimulationResult run(mpc::SchemeKind k, mpc::Correction c, double disturbance_v) {
    config::Config cfg = cfg_;
    cfg.controller.correction = c;
    cfg.sim.motor_disturbance_v = disturbance_v;
    cfg.sim.motor_disturbance_start_s = 10.0;
    return app::simulate(cfg, *plant_, models_, k, 30.0);
  }
  config::Config cfg_;
  std::unique_ptr<hal::BeamModel> plant_;
  mpc::PlantStepModels models_;
};

TEST_F(Disturbance, LabRigDefaultIsTheObserver) {
  EXPECT_EQ(cfg_.controller.correction, mpc::Correction::kObserver);
}

// Issue 5: within 0.1 deg of the setpoint at 30 s, 20 s after a 0.5 V step at the motor. The
// bias correction models the disturbance as a constant output offset, so on the integrating
// angle it settles where the controller's integral-free law balances the ramp: about 4.7 deg
// off here, far outside the band (the check can fail).
TEST_F(Disturbance, ObserverHoldsTheAngleWithinATenthOfADegreeWhereBiasDoesNot) {
  const double sp = cfg_.motion.setpoint_deg;
  for (const mpc::SchemeKind k : kAllSchemes) {
    const app::SimulationResult obs = run(k, mpc::Correction::kObserver, 0.5);
    const app::SimulationResult bias = run(k, mpc::Correction::kBias, 0.5);
    ASSERT_FALSE(obs.faulted) << obs.fault;
    ASSERT_FALSE(bias.faulted) << bias.fault;
    // The hub angle at t = 30 s exactly (the last sub-step of the truth trace).
    const double theta_obs = obs.trace.theta_deg.back();
    const double theta_bias = bias.trace.theta_deg.back();
    EXPECT_NEAR(theta_obs, sp, 0.1) << mpc::to_string(k);
    EXPECT_NEAR(obs.metrics.theta_final_deg, sp, 0.1) << mpc::to_string(k);
    EXPECT_GT(std::abs(theta_bias - sp), 1.0) << mpc::to_string(k);
  }
}

// The slope correction is offset-free too (it extrapolates the measured ramp of d), the
// third option of controller.correction.
TEST_F(Disturbance, SlopeCorrectionAlsoRemovesTheOffset) {
  const app::SimulationResult r = run(mpc::SchemeKind::kMP, mpc::Correction::kSlope, 0.5);
  ASSERT_FALSE(r.faulted) << r.fault;
  EXPECT_NEAR(r.trace.theta_deg.back(), cfg_.motion.setpoint_deg, 0.1);
}

// Without a disturbance the observer keeps the vibration performance of the bias: the goal of
// issue 5 for MP on lab-rig is at most 0.046 mm of tip over 14-15 s (a tenth of the paper's
// MP), and the filter must not turn sensor noise and ADC steps into motor jitter that spends it.
TEST_F(Disturbance, ObserverWithoutDisturbanceMeetsTheMpVibrationGoal) {
  const app::SimulationResult r = run(mpc::SchemeKind::kMP, mpc::Correction::kObserver, 0.0);
  ASSERT_FALSE(r.faulted) << r.fault;
  ASSERT_TRUE(r.metrics.tip_max_14_15_mm.has_value());
  EXPECT_LT(*r.metrics.tip_max_14_15_mm, 0.046);
  EXPECT_NEAR(r.metrics.theta_final_deg, cfg_.motion.setpoint_deg, 0.05);
}

// With an exact model, no noise and an ideal DAQ the deviation y - profile is zero, the
// observer's state stays at zero and its correction adds nothing: the moves equal the bias
// law's. paper-simulation is that rig (ideal DAQ, no noise, exact ZOH models), for the schemes
// whose motor controller models every MV (in PC and MP the PZT controller's action on the angle
// is a deviation for the motor controller, which the observer rightly takes as disturbance).
// Tolerance: the deviation is a difference of sums of ~3000 terms of ~1 V, so ~1e-13 V of
// rounding enters the filter, whose disturbance gain (1 / C B_m, the one-step effect of v_m on
// V_theta is ~1e-5) and the controller amplify it by up to ~1e5: 1e-8 V (measured 2e-9 V).
TEST_F(Disturbance, ObserverEqualsBiasWhenTheModelIsExactAndTheSensorsIdeal) {
  load("paper-simulation");
  for (const mpc::SchemeKind k :
       {mpc::SchemeKind::kNC, mpc::SchemeKind::kMC, mpc::SchemeKind::kMIMO}) {
    const app::SimulationResult obs = run(k, mpc::Correction::kObserver, 0.0);
    const app::SimulationResult bias = run(k, mpc::Correction::kBias, 0.0);
    ASSERT_EQ(obs.samples.size(), bias.samples.size());
    double worst = 0.0;
    for (std::size_t i = 0; i < obs.samples.size(); ++i) {
      for (std::size_t j = 0; j < 2; ++j) {
        worst = std::max(worst, std::abs(obs.samples[i].u_cmd[j] - bias.samples[i].u_cmd[j]));
      }
    }
    EXPECT_LT(worst, 1e-8) << mpc::to_string(k);
  }
}

}  // namespace
}  // namespace flexctl
