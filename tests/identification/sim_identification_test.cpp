// Identification of the simulated lab rig (hal::SimDaq: beam plant, 16-bit DAQ, amplifiers,
// sensor noise) played through the plan player the way the loop does it, against the plant's
// exact ZOH step responses.

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/sim_daq.hpp"
#include "flexctl/identification/estimate.hpp"
#include "flexctl/identification/plan.hpp"

namespace flexctl::identification {
namespace {

constexpr double kTs = 0.01;
constexpr int kModelLength = 3000;  // 30 s, the rig's model length
constexpr double kNoiseV = 0.5e-3;  // lab rig: 0.5 mV rms on both inputs

/// The brief's bounds: coefficients within 3 % of each pair's max |a|, slope within 2 %.
constexpr double kCoefficientTolerance = 0.03;
constexpr double kSlopeTolerance = 0.02;

/// The lab rig (the lab-rig preset): strain gauge at 0.05 m (GF 2.1, 5 V, quarter bridge,
/// x2000), 16-bit DAQ on +-10 V, motor amplifier 2.4 V/V to +-24 V, PZT 20 V/V to +-200 V.
struct LabRig {
  hal::PlantParams plant;
  hal::AmplifiersParams amplifiers;
  hal::DaqParams daq;
  hal::SimParams sim;

  LabRig() {
    plant.vibration_sensor = hal::VibrationSensor::kStrainGauge;
    plant.strain_gauge = hal::StrainGaugeParams{0.05, 2.1, 5.0, 0.25, 2000.0};
    amplifiers.motor = hal::AmplifierParams{2.4, 24.0};
    amplifiers.pzt = hal::AmplifierParams{20.0, 200.0};
    daq.resolution_bits = 16;
    daq.ideal = false;
    daq.theta_in = hal::AnalogChannel{0, -10.0, 10.0};
    daq.strain_in = hal::AnalogChannel{1, -10.0, 10.0};
    daq.motor_out = hal::AnalogChannel{0, -10.0, 10.0};
    daq.pzt_out = hal::AnalogChannel{1, -10.0, 10.0};
    sim.substep_ms = 1.0;
    sim.seed = 42;
    sim.noise = hal::SimNoiseParams{kNoiseV, kNoiseV};
  }
};

/// The plan of `config::IdentificationParams`' defaults (the lab-rig preset keeps them).
PlanParams lab_plan() {
  PlanParams p;
  p.motor_amplitude_v = 2.0;
  p.pzt_amplitude_v = 100.0;
  p.motor_pulse_s = 0.5;
  p.hold_s = 30.0;
  p.rest_s = 5.0;
  p.repeats = 3;
  p.travel_limit_rad = 60.0 * std::numbers::pi / 180.0;
  p.motor_limit_v = 24.0;
  p.pzt_limit_v = 200.0;
  return p;
}

struct Outcome {
  Identification id;
  double peak_theta_rad = 0.0;
  std::array<std::array<double, 2>, 2> error{};  ///< max |a - exact| / max |exact|
  double slope_error = 0.0;                      ///< relative
  std::array<std::array<double, 2>, 2> scale{};  ///< max |exact|
};

/// read -> player -> write -> record, as the loop does, then estimation.
Outcome identify(const LabRig& rig, const PlanParams& params) {
  const hal::BeamModel model(rig.plant);
  hal::SimDaq daq(model, rig.amplifiers, rig.daq, rig.sim, kTs);
  const StepTestPlan plan(params, kTs);
  PlanPlayer player(plan);
  Recording rec(plan.length());
  Outcome out;
  const double k_theta = rig.plant.potentiometer.gain_v_per_rad;
  for (;;) {
    hal::DaqInputs in;
    EXPECT_EQ(daq.read(in), hal::IoStatus::kOk);
    PlanOutputs u;
    const PlayerStatus status = player.step(in.v_theta_v / k_theta, u);
    if (status != PlayerStatus::kRunning) {
      EXPECT_EQ(status, PlayerStatus::kDone) << to_string(player.abort_reason());
      break;
    }
    hal::DaqOutputs applied;
    (void)daq.write(hal::DaqOutputs{u.v_m_v, u.v_p_v}, applied);
    EXPECT_TRUE(rec.push(in.v_theta_v, in.v_vib_v, applied.v_m_v, applied.v_p_v));
    out.peak_theta_rad = std::max(out.peak_theta_rad, std::abs(daq.truth().theta_rad));
  }
  (void)daq.make_safe();
  EstimateOptions options;
  options.model_length = kModelLength;
  options.adc_step_v = {20.0 / 65536.0, 20.0 / 65536.0};
  out.id = estimate(plan, rec, options);

  for (int mv = 0; mv < 2; ++mv) {
    const Eigen::MatrixXd exact =
        hal::step_responses(model, mv == 0 ? hal::kMotorInput : hal::kPztInput, kTs, kModelLength);
    for (int cv = 0; cv < 2; ++cv) {
      const auto ucv = static_cast<std::size_t>(cv);
      const auto umv = static_cast<std::size_t>(mv);
      const Eigen::VectorXd& a = out.id.models.pair[ucv][umv].coefficients();
      out.scale[ucv][umv] = exact.col(cv).cwiseAbs().maxCoeff();
      out.error[ucv][umv] = (a - exact.col(cv)).cwiseAbs().maxCoeff() / out.scale[ucv][umv];
      if (cv == 0 && mv == 0) {
        const double slope = exact(kModelLength - 1, 0) - exact(kModelLength - 2, 0);
        out.slope_error = (out.id.models.pair[0][0].slope() - slope) / slope;
      }
    }
  }
  return out;
}

std::string summary(const Outcome& o, const char* title) {
  char buf[512];
  const IdentificationReport& r = o.id.report;
  std::snprintf(buf, sizeof buf,
                "%s: %lld samples (%.0f s); max |a - exact| / max |exact|: theta/motor %.3f %%, "
                "theta/pzt %.1f %%, vibration/motor %.3f %%, vibration/pzt %.3f %%; slope %.3f "
                "%%; FIR %d / %d / %d / %d samples; noise %.3g / %.3g V",
                title, static_cast<long long>(r.samples), static_cast<double>(r.samples) * kTs,
                100 * o.error[0][0], 100 * o.error[0][1], 100 * o.error[1][0], 100 * o.error[1][1],
                100 * o.slope_error, r.pair[0][0].fir_length, r.pair[0][1].fir_length,
                r.pair[1][0].fir_length, r.pair[1][1].fir_length, r.noise_v[0], r.noise_v[1]);
  return buf;
}

void expect_identified(const Outcome& o, int cv, int mv) {
  const auto ucv = static_cast<std::size_t>(cv);
  const auto umv = static_cast<std::size_t>(mv);
  EXPECT_LT(o.error[ucv][umv], kCoefficientTolerance) << "pair [" << cv << "][" << mv << "]";
  EXPECT_EQ(o.id.models.pair[ucv][umv].integrating(), cv == 0 && mv == 0);
  EXPECT_TRUE(o.id.report.pair[ucv][umv].significant);
}

TEST(SimIdentification, LabRigStepPlanMatchesTheExactZohStepResponses) {
  const LabRig rig;
  const Outcome o = identify(rig, lab_plan());
  std::printf("%s\n", summary(o, "lab rig, step plan").c_str());
  RecordProperty("summary", summary(o, "step plan"));
  expect_identified(o, 0, 0);
  expect_identified(o, 1, 0);
  expect_identified(o, 1, 1);
  EXPECT_LT(std::abs(o.slope_error), kSlopeTolerance);
  EXPECT_EQ(o.id.report.block[0].repeats_used, 3);
  EXPECT_EQ(o.id.report.block[1].repeats_used, 3);
  // The pulses move the arm by A w k_u / B_m = 2 V * 0.5 s * 0.06 / 0.95 = 3.6 deg at most
  // (plus the creep under the DAC's 0 V code), far inside the 60 deg travel limit.
  EXPECT_LT(o.peak_theta_rad, 5.0 * std::numbers::pi / 180.0);

  // theta <- v_p is below the noise: max |a| = 1.7e-6 V/V, so 100 V moves V_theta by 0.17 mV
  // against 0.5 mV of noise and a 0.3 mV ADC step. Six averaged edges leave a coefficient
  // noise of sigma / (A sqrt(6)) = 2.1e-6 V/V, larger than the response itself: 3 % of max |a|
  // would take about 2400 times the repeats. What the estimator must do is say so and stay
  // within the noise floor instead of inventing a response.
  const double floor = kNoiseV / (lab_plan().pzt_amplitude_v * std::sqrt(6.0));
  EXPECT_FALSE(o.id.report.pair[0][1].significant);
  EXPECT_FALSE(o.id.models.pair[0][1].integrating());
  EXPECT_LT(o.error[0][1] * o.scale[0][1], 3.0 * floor);
}

TEST(SimIdentification, LabRigPrbsPlanMatchesTheExactZohStepResponses) {
  const LabRig rig;
  PlanParams p = lab_plan();
  p.prbs = true;
  const Outcome o = identify(rig, p);
  std::printf("%s\n", summary(o, "lab rig, PRBS plan").c_str());
  RecordProperty("summary", summary(o, "PRBS plan"));
  expect_identified(o, 0, 0);
  expect_identified(o, 1, 0);
  expect_identified(o, 1, 1);
  EXPECT_LT(std::abs(o.slope_error), kSlopeTolerance);
  // theta <- v_p: the PRBS block's 163 s of excitation may lift it just above the significance
  // ratio, but the coefficients stay at the noise floor of the step plan's test above.
  const double floor = kNoiseV / (p.pzt_amplitude_v * std::sqrt(6.0));
  EXPECT_FALSE(o.id.models.pair[0][1].integrating());
  EXPECT_LT(o.error[0][1] * o.scale[0][1], 3.0 * floor);
  EXPECT_LT(o.peak_theta_rad, 5.0 * std::numbers::pi / 180.0);
}

TEST(SimIdentification, AllFourPairsWhenTheNoiseAllows) {
  // Same rig with an ideal DAQ and 1 uV of noise: theta <- v_p is then 170 times above the
  // noise and must meet the same 3 % as the others (the method is not the limit above).
  LabRig rig;
  rig.daq.ideal = true;
  rig.sim.noise = hal::SimNoiseParams{1e-6, 1e-6};
  const Outcome o = identify(rig, lab_plan());
  std::printf("%s\n", summary(o, "ideal DAQ, 1 uV noise").c_str());
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) expect_identified(o, cv, mv);
  }
  EXPECT_LT(std::abs(o.slope_error), kSlopeTolerance);
}

}  // namespace
}  // namespace flexctl::identification
