// SimDaq: the DAQ model around the plant (codes, rails, noise, faults, time base, allocation).

#include "flexctl/hal/sim_daq.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "hal/test_helpers.hpp"
#include "support/alloc_counter.hpp"

namespace flexctl::hal {
namespace {

using testing::paper_plant;

// One LSB of a 16-bit code over +-10 V.
constexpr double kLsb = 20.0 / 65535.0;
// Codes are reconstructed as min + raw * LSB: exact up to a few ulps of 10 V.
constexpr double kCodeTol = 1e-12;
constexpr double kPeriod = 0.01;

// A rig with unit amplifiers so that DAQ volts are actuator volts.
AmplifiersParams unit_amplifiers() {
  AmplifiersParams a;
  a.motor = {1.0, 1e9};
  a.pzt = {1.0, 1e9};
  return a;
}

class SimDaqTest : public ::testing::Test {
 protected:
  SimDaqTest() : model_(paper_plant()) {}

  SimDaq make(const DaqParams& daq = {}, const SimParams& sim = {},
              const AmplifiersParams& amps = unit_amplifiers()) {
    return SimDaq(model_, amps, daq, sim, kPeriod);
  }

  BeamModel model_;
};

double code_of(double v, double min_v = -10.0) { return (v - min_v) / kLsb; }

TEST_F(SimDaqTest, FirstReadSamplesTheInitialStateThenEachReadAdvancesOnePeriod) {
  SimDaq daq = make();
  DaqInputs in;
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  EXPECT_EQ(daq.time_s(), 0.0);
  ASSERT_EQ(daq.substeps().size(), 1u);
  EXPECT_EQ(daq.substeps()[0].t_s, 0.0);
  EXPECT_EQ(daq.substeps_per_period(), 10);
  DaqOutputs applied;
  ASSERT_EQ(daq.write(DaqOutputs{3.0, 0.0}, applied), IoStatus::kOk);
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  EXPECT_DOUBLE_EQ(daq.time_s(), kPeriod);
  ASSERT_EQ(daq.substeps().size(), 10u);
  for (std::size_t k = 0; k < 10; ++k) {
    EXPECT_NEAR(daq.substeps()[k].t_s, 1e-3 * static_cast<double>(k + 1), 1e-15);
    EXPECT_DOUBLE_EQ(daq.substeps()[k].v_m_v, applied.v_m_v);  // held over the period
  }
  EXPECT_EQ(daq.substeps()[9].theta_rad, daq.truth().theta_rad);
  EXPECT_GT(daq.truth().theta_rad, 0.0);
  for (int k = 0; k < 98; ++k) ASSERT_EQ(daq.read(in), IoStatus::kOk);
  EXPECT_NEAR(daq.time_s(), 99 * kPeriod, 1e-12);  // sample count x period, no clock
  EXPECT_NEAR(daq.plant().t_s(), 0.99, 1e-12);
}

// Lifted periods (the default) and sub-stepped ones are the same plant: every sub-step's truth
// agrees to round-off over 10 s of changing outputs (SimPlant.LiftedPeriodEqualsItsSubSteps
// bounds the lift itself). They are not bit for bit the same, which shows the default lifts.
TEST_F(SimDaqTest, LiftedAndSubSteppedPeriodsGiveTheSameTruth) {
  SimDaq lifted = make();
  SimDaq stepped(model_, unit_amplifiers(), DaqParams{}, SimParams{}, kPeriod,
                 {.lift_periods = false});
  DaqInputs in;
  DaqOutputs applied;
  double peak = 0.0, diff = 0.0;
  for (int k = 0; k <= 1000; ++k) {
    ASSERT_EQ(lifted.read(in), IoStatus::kOk);
    ASSERT_EQ(stepped.read(in), IoStatus::kOk);
    ASSERT_EQ(lifted.substeps().size(), stepped.substeps().size());
    for (std::size_t j = 0; j < lifted.substeps().size(); ++j) {
      const PlantTruth& a = lifted.substeps()[j];
      const PlantTruth& b = stepped.substeps()[j];
      ASSERT_EQ(a.t_s, b.t_s);
      ASSERT_EQ(a.v_m_v, b.v_m_v);
      peak = std::max(peak, std::abs(b.tip_m));
      diff = std::max(diff, std::abs(a.tip_m - b.tip_m));
    }
    const DaqOutputs u{2.0 * std::sin(0.05 * k), 9.0 * std::cos(0.11 * k)};
    (void)lifted.write(u, applied);
    (void)stepped.write(u, applied);
  }
  ASSERT_GT(peak, 0.0);
  EXPECT_LT(diff, 1e-12 * peak);
  EXPECT_GT(diff, 0.0);
}

TEST_F(SimDaqTest, InputsAndOutputsAreQuantisedToOneLsb) {
  SimDaq daq = make();
  DaqInputs in;
  DaqOutputs applied;
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  // Zero is not a code on a bipolar 16-bit range: 0 V is code 32768 = +LSB/2.
  ASSERT_EQ(daq.write(DaqOutputs{0.0, 0.0}, applied), IoStatus::kOk);
  EXPECT_NEAR(applied.v_m_v, -10.0 + 32768.0 * kLsb, kCodeTol);
  ASSERT_EQ(daq.write(DaqOutputs{1.234567, -0.5}, applied), IoStatus::kOk);
  for (const double v : {applied.v_m_v, applied.v_p_v}) {
    EXPECT_NEAR(code_of(v), std::round(code_of(v)), 1e-7);
  }
  EXPECT_NEAR(applied.v_m_v, 1.234567, kLsb / 2.0);
  EXPECT_NEAR(applied.v_p_v, -0.5, kLsb / 2.0);
  // Inputs: every reading sits on the code grid, within half an LSB of the sensor voltage.
  ASSERT_EQ(daq.write(DaqOutputs{5.0, 0.0}, applied), IoStatus::kOk);
  int distinct = 0;
  double last = 0.0;
  for (int k = 0; k < 50; ++k) {
    ASSERT_EQ(daq.read(in), IoStatus::kOk);
    EXPECT_NEAR(code_of(in.v_theta_v), std::round(code_of(in.v_theta_v)), 1e-7);
    EXPECT_NEAR(code_of(in.v_vib_v), std::round(code_of(in.v_vib_v)), 1e-7);
    EXPECT_LE(std::abs(in.v_theta_v - daq.plant().v_theta_v()), kLsb / 2.0 + kCodeTol);
    EXPECT_LE(std::abs(in.v_vib_v - daq.plant().v_vib_v()), kLsb / 2.0 + kCodeTol);
    if (in.v_theta_v != last) ++distinct;
    last = in.v_theta_v;
  }
  EXPECT_GT(distinct, 10);  // the angle really moved through codes
}

TEST_F(SimDaqTest, IdealDaqBypassesCodesRangesAndRails) {
  DaqParams d;
  d.ideal = true;
  SimDaq daq = make(d);
  DaqInputs in;
  DaqOutputs applied;
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  ASSERT_EQ(daq.write(DaqOutputs{1.234567, 1500.0}, applied), IoStatus::kOk);  // kV on the PZT
  EXPECT_EQ(applied.v_m_v, 1.234567);
  EXPECT_EQ(applied.v_p_v, 1500.0);
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  EXPECT_EQ(in.v_theta_v, daq.plant().v_theta_v());
  EXPECT_EQ(in.v_vib_v, daq.plant().v_vib_v());
  EXPECT_EQ(daq.truth().v_p_v, 1500.0);
}

TEST_F(SimDaqTest, AmplifierGainScalesDaqVoltsToTheActuator) {
  DaqParams d;
  d.ideal = true;
  SimDaq daq = make(d, {}, AmplifiersParams{});  // 2.4 V/V motor, 20 V/V PZT
  DaqInputs in;
  DaqOutputs applied;
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  ASSERT_EQ(daq.write(DaqOutputs{12.0, 100.0}, applied), IoStatus::kOk);
  EXPECT_NEAR(applied.v_m_v, 12.0, 1e-12);
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  EXPECT_NEAR(daq.truth().v_m_v, 12.0, 1e-12);
  EXPECT_NEAR(daq.truth().v_p_v, 100.0, 1e-12);
}

TEST_F(SimDaqTest, RailsSetTheSaturationFlags) {
  DaqParams d;
  d.theta_in = {0, -0.05, 0.05};  // a narrow range that the rotation leaves quickly
  SimDaq daq = make(d);
  DaqInputs in;
  DaqOutputs applied;
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  EXPECT_FALSE(in.theta_saturated);
  // Outputs beyond the DAC range are clamped to the rail and reported.
  EXPECT_EQ(daq.write(DaqOutputs{15.0, -12.0}, applied), IoStatus::kSaturated);
  EXPECT_NEAR(applied.v_m_v, 10.0, kCodeTol);
  EXPECT_NEAR(applied.v_p_v, -10.0, kCodeTol);
  IoStatus s = IoStatus::kOk;
  for (int k = 0; k < 200 && s == IoStatus::kOk; ++k) s = daq.read(in);
  EXPECT_EQ(s, IoStatus::kSaturated);
  EXPECT_TRUE(in.theta_saturated);
  EXPECT_FALSE(in.vib_saturated);
  EXPECT_NEAR(in.v_theta_v, 0.05, kCodeTol);
  EXPECT_GT(daq.plant().v_theta_v(), 0.05);
}

SimParams with_fault(SimFaultKind kind, SimFaultChannel channel, double at_s) {
  SimParams sim;
  sim.fault.kind = kind;
  sim.fault.channel = channel;
  sim.fault.at_s = at_s;
  return sim;
}

// Reads until time_s() reaches t, writing `vm` every sample.
void run_until(SimDaq& daq, double t, double vm, DaqInputs& in, IoStatus& last) {
  DaqOutputs applied;
  while (daq.time_s() < t - 1e-9) {
    last = daq.read(in);
    (void)daq.write(DaqOutputs{vm, 0.0}, applied);
  }
}

TEST_F(SimDaqTest, StuckFaultFreezesTheInputAtItsValueAtOnset) {
  SimDaq daq = make({}, with_fault(SimFaultKind::kStuck, SimFaultChannel::kTheta, 0.5));
  DaqInputs in;
  IoStatus s = IoStatus::kOk;
  run_until(daq, 0.49, 5.0, in, s);
  ASSERT_EQ(s, IoStatus::kOk);
  const double before = in.v_theta_v;
  ASSERT_EQ(daq.read(in), IoStatus::kOk);  // the 0.5 s sample: still the true value
  const double at_onset = in.v_theta_v;
  EXPECT_GT(at_onset, before);
  EXPECT_NEAR(at_onset, daq.plant().v_theta_v(), kLsb);
  const double vib_before = in.v_vib_v;
  for (int k = 0; k < 50; ++k) {
    ASSERT_EQ(daq.read(in), IoStatus::kOk);
    EXPECT_EQ(in.v_theta_v, at_onset);
  }
  EXPECT_GT(daq.plant().v_theta_v(), at_onset + 100.0 * kLsb);  // the joint kept turning
  EXPECT_NE(in.v_vib_v, vib_before);                            // the other channel is live
}

TEST_F(SimDaqTest, RailFaultPinsTheCodeAtMaxdata) {
  SimDaq daq = make({}, with_fault(SimFaultKind::kRail, SimFaultChannel::kStrain, 0.2));
  DaqInputs in;
  IoStatus s = IoStatus::kOk;
  run_until(daq, 0.19, 1.0, in, s);
  ASSERT_EQ(s, IoStatus::kOk);
  EXPECT_FALSE(in.vib_saturated);
  EXPECT_EQ(daq.read(in), IoStatus::kSaturated);
  EXPECT_TRUE(in.vib_saturated);
  EXPECT_FALSE(in.theta_saturated);
  EXPECT_NEAR(in.v_vib_v, 10.0, kCodeTol);
}

TEST_F(SimDaqTest, NanFaultReportsNonFinite) {
  SimDaq daq = make({}, with_fault(SimFaultKind::kNan, SimFaultChannel::kTheta, 0.1));
  DaqInputs in;
  IoStatus s = IoStatus::kOk;
  run_until(daq, 0.09, 0.0, in, s);
  ASSERT_EQ(s, IoStatus::kOk);
  EXPECT_EQ(daq.read(in), IoStatus::kNonFinite);
  EXPECT_TRUE(std::isnan(in.v_theta_v));
  EXPECT_TRUE(std::isfinite(in.v_vib_v));
}

TEST_F(SimDaqTest, ReadErrorFaultFailsTheReadButTimeGoesOn) {
  SimDaq daq = make({}, with_fault(SimFaultKind::kReadError, SimFaultChannel::kTheta, 0.1));
  DaqInputs in;
  IoStatus s = IoStatus::kOk;
  run_until(daq, 0.09, 0.0, in, s);
  ASSERT_EQ(s, IoStatus::kOk);
  in.v_theta_v = 123.0;
  EXPECT_EQ(daq.read(in), IoStatus::kReadError);
  EXPECT_EQ(in.v_theta_v, 123.0);  // not updated
  EXPECT_NEAR(daq.time_s(), 0.1, 1e-12);
  EXPECT_EQ(daq.read(in), IoStatus::kReadError);
  EXPECT_NEAR(daq.time_s(), 0.11, 1e-12);
}

TEST_F(SimDaqTest, WriteErrorFaultKeepsThePreviousOutputs) {
  SimDaq daq = make({}, with_fault(SimFaultKind::kWriteError, SimFaultChannel::kTheta, 0.1));
  DaqInputs in;
  DaqOutputs applied;
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  ASSERT_EQ(daq.write(DaqOutputs{2.0, 1.0}, applied), IoStatus::kOk);
  const double held = applied.v_m_v;
  IoStatus s = IoStatus::kOk;
  run_until(daq, 0.1, 2.0, in, s);
  EXPECT_EQ(daq.write(DaqOutputs{-3.0, 0.0}, applied), IoStatus::kWriteError);
  EXPECT_EQ(applied.v_m_v, held);
  EXPECT_EQ(daq.make_safe(), IoStatus::kWriteError);
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  EXPECT_EQ(daq.truth().v_m_v, held);
}

TEST_F(SimDaqTest, SlowReadTimesOutInSteppedTimeAndSleepsInRealTime) {
  SimParams sim = with_fault(SimFaultKind::kSlowRead, SimFaultChannel::kTheta, 0.05);
  sim.fault.slow_read_ms = 1.0;
  SimDaq daq = make({}, sim);
  DaqInputs in;
  IoStatus s = IoStatus::kOk;
  run_until(daq, 0.04, 0.0, in, s);
  ASSERT_EQ(s, IoStatus::kOk);
  EXPECT_EQ(daq.read(in), IoStatus::kTimeout);
  daq.set_real_time(true);
  EXPECT_EQ(daq.read(in), IoStatus::kOk);  // late, but it answers (timing is not asserted)
}

std::vector<double> theta_readings(SimDaq& daq, int n) {
  std::vector<double> v;
  DaqInputs in;
  for (int k = 0; k < n; ++k) {
    EXPECT_EQ(daq.read(in), IoStatus::kOk);
    v.push_back(in.v_theta_v);
  }
  return v;
}

TEST_F(SimDaqTest, NoiseIsSeededAndReproducible) {
  DaqParams d;
  d.ideal = true;  // no quantisation: the readings are the noise itself (plant at rest)
  SimParams sim;
  sim.noise.theta_v = 2e-3;
  sim.noise.strain_v = 1e-3;
  SimDaq a = make(d, sim);
  SimDaq b = make(d, sim);
  sim.seed = 43;
  SimDaq c = make(d, sim);
  const int n = 4000;
  const std::vector<double> va = theta_readings(a, n);
  const std::vector<double> vb = theta_readings(b, n);
  const std::vector<double> vc = theta_readings(c, n);
  EXPECT_EQ(va, vb);
  int same = 0;
  for (int k = 0; k < n; ++k)
    same += va[static_cast<std::size_t>(k)] == vc[static_cast<std::size_t>(k)];
  EXPECT_EQ(same, 0);
  double mean = 0.0;
  double sq = 0.0;
  for (double v : va) {
    mean += v;
    sq += v * v;
  }
  mean /= n;
  const double sd = std::sqrt(sq / n - mean * mean);
  // Sampling error of the std estimate: 1/sqrt(2n) ~ 1.1 %; 5 % is > 4 sigma.
  EXPECT_NEAR(sd / 2e-3, 1.0, 0.05);
  EXPECT_NEAR(mean, 0.0, 4.0 * 2e-3 / std::sqrt(n));
}

TEST_F(SimDaqTest, MotorDisturbanceAppearsFromItsStartTime) {
  DaqParams d;
  d.ideal = true;
  SimParams sim;
  sim.motor_disturbance_v = 0.5;
  sim.motor_disturbance_start_s = 0.3;
  SimDaq daq = make(d, sim);
  DaqInputs in;
  IoStatus s = IoStatus::kOk;
  run_until(daq, 0.3, 0.0, in, s);
  for (const PlantTruth& t : daq.substeps()) EXPECT_EQ(t.v_m_v, 0.0);
  EXPECT_EQ(daq.truth().theta_rad, 0.0);
  ASSERT_EQ(daq.read(in), IoStatus::kOk);
  for (const PlantTruth& t : daq.substeps()) EXPECT_EQ(t.v_m_v, 0.5);
  EXPECT_GT(daq.truth().theta_rad, 0.0);
}

TEST_F(SimDaqTest, ReadWriteCyclesAreAllocationFree) {
  ASSERT_TRUE(flexctl::test::allocation_counter_works());
  PlantParams p = paper_plant();
  p.gear.backlash_rad = 0.005;
  p.gear.coulomb_friction_nm = 0.02;
  const BeamModel nonlinear(p);
  SimParams sim;
  sim.noise.theta_v = 1e-3;
  sim.noise.strain_v = 1e-3;
  sim.motor_disturbance_v = 0.1;
  SimDaq linear_daq(model_, AmplifiersParams{}, DaqParams{}, sim, kPeriod);
  SimDaq gear_daq(nonlinear, AmplifiersParams{}, DaqParams{}, sim, kPeriod);
  DaqInputs in;
  DaqOutputs applied;
  const flexctl::test::AllocationCounter counter;
  for (int k = 0; k < 10000; ++k) {
    const double vm = (k / 300) % 2 == 0 ? 2.0 : -2.0;
    (void)linear_daq.read(in);
    (void)linear_daq.write(DaqOutputs{vm, 50.0}, applied);
    (void)gear_daq.read(in);
    (void)gear_daq.write(DaqOutputs{vm, 50.0}, applied);
  }
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_EQ(linear_daq.substeps().size(), 10u);
}

TEST_F(SimDaqTest, RejectsBadSettingsNamingThem) {
  const auto expect_invalid = [this](const DaqParams& d, const SimParams& s, double period,
                                     const std::string& key) {
    try {
      SimDaq daq(model_, AmplifiersParams{}, d, s, period);
      ADD_FAILURE() << "no exception for " << key;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  };
  expect_invalid({}, {}, 0.0105, "loop.period_ms (10.5)");
  DaqParams d;
  d.theta_in.min_v = 5.0;
  d.theta_in.max_v = -5.0;
  expect_invalid(d, {}, kPeriod, "daq.theta_in");
  d = DaqParams{};
  d.resolution_bits = 0;
  expect_invalid(d, {}, kPeriod, "daq.resolution_bits (0)");
  SimParams s;
  s.noise.strain_v = -1.0;
  expect_invalid({}, s, kPeriod, "sim.noise.strain_v (-1)");
  s = SimParams{};
  s.fault.at_s = -2.0;
  expect_invalid({}, s, kPeriod, "sim.fault.at_s (-2)");
}

}  // namespace
}  // namespace flexctl::hal
