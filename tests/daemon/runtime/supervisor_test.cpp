#include "flexctl/runtime/supervisor.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

#include "daemon/doubles.hpp"
#include "flexctl/runtime/scheme_law.hpp"

namespace flexctl::runtime {
namespace {

using hal::DaqInputs;
using hal::IoStatus;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kThetaGain = 0.3979;  // k_theta of the paper's potentiometer [V/rad]

double theta_v(double deg) { return deg * std::numbers::pi / 180.0 * kThetaGain; }

DaqInputs inputs(double theta, double vib = 0.0) {
  DaqInputs in;
  in.v_theta_v = theta;
  in.v_vib_v = vib;
  return in;
}

class SupervisorTest : public ::testing::Test {
 protected:
  SupervisorTest() {
    params_.theta_limit_deg = 120.0;
    params_.vibration_limit_v = 9.5;
    params_.stuck_samples = 5;
    params_.qp_iteration_limit_burst = 3;
    sensors_.theta_gain_v_per_rad = kThetaGain;
  }
  [[nodiscard]] Supervisor make(int overrun_burst = 4) const {
    return Supervisor(params_, overrun_burst, sensors_);
  }

  config::SupervisorParams params_;
  SensorContext sensors_;
};

TEST_F(SupervisorTest, StartsSafeArmsAndLatchesTheFirstFault) {
  Supervisor s = make();
  EXPECT_EQ(s.state(), SupervisorState::kSafe);
  EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(0.1), false), Fault::kNone);
  EXPECT_TRUE(s.arm());
  EXPECT_EQ(s.state(), SupervisorState::kArmed);
  EXPECT_EQ(s.check_inputs(IoStatus::kReadError, inputs(0.1), false), Fault::kDaqReadError);
  EXPECT_EQ(s.state(), SupervisorState::kFault);
  // Latched: a later fault is not recorded over the first, and arming is refused.
  EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(kNaN), false), Fault::kNone);
  EXPECT_EQ(s.fault(), Fault::kDaqReadError);
  EXPECT_FALSE(s.arm());
  EXPECT_EQ(s.state(), SupervisorState::kFault);
}

TEST_F(SupervisorTest, DisarmReturnsToSafeButNeverClearsAFault) {
  Supervisor s = make();
  s.disarm();  // SAFE stays SAFE
  EXPECT_EQ(s.state(), SupervisorState::kSafe);
  ASSERT_TRUE(s.arm());
  s.disarm();
  EXPECT_EQ(s.state(), SupervisorState::kSafe);
  EXPECT_EQ(s.check_inputs(IoStatus::kReadError, inputs(0.1), false), Fault::kDaqReadError);
  s.disarm();
  EXPECT_EQ(s.state(), SupervisorState::kFault);
  EXPECT_EQ(s.fault(), Fault::kDaqReadError);
}

TEST_F(SupervisorTest, FaultWhileSafeRefusesArming) {
  Supervisor s = make();
  EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(theta_v(130.0)), false), Fault::kAngleLimit);
  EXPECT_FALSE(s.arm());
}

TEST_F(SupervisorTest, InputChecksNameTheFaultChannelAndNumbers) {
  struct Case {
    IoStatus status;
    DaqInputs in;
    Fault fault;
    InputChannel channel;
  };
  DaqInputs rail_vib = inputs(0.0, 10.0);
  rail_vib.vib_saturated = true;
  DaqInputs rail_theta = inputs(10.0, 0.0);
  rail_theta.theta_saturated = true;
  const Case cases[] = {
      {IoStatus::kSaturated, rail_theta, Fault::kSensorRail, InputChannel::kTheta},
      {IoStatus::kSaturated, rail_vib, Fault::kSensorRail, InputChannel::kVibration},
      {IoStatus::kNonFinite, inputs(0.0, kNaN), Fault::kNonFiniteInput, InputChannel::kVibration},
      {IoStatus::kOk, inputs(kNaN, 0.0), Fault::kNonFiniteInput, InputChannel::kTheta},
      {IoStatus::kOk, inputs(theta_v(-121.0)), Fault::kAngleLimit, InputChannel::kTheta},
      {IoStatus::kOk, inputs(0.0, -9.6), Fault::kVibrationLimit, InputChannel::kVibration},
      {IoStatus::kReadError, inputs(0.0), Fault::kDaqReadError, InputChannel::kNone},
      {IoStatus::kTimeout, inputs(0.0), Fault::kDaqTimeout, InputChannel::kNone},
  };
  for (const Case& c : cases) {
    Supervisor s = make();
    ASSERT_TRUE(s.arm());
    EXPECT_EQ(s.check_inputs(c.status, c.in, false), c.fault) << to_string(c.fault);
    EXPECT_EQ(s.fault_info().channel, c.channel) << to_string(c.fault);
  }
  Supervisor s = make();
  EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(theta_v(-121.0)), false), Fault::kAngleLimit);
  EXPECT_NEAR(s.fault_info().value, -121.0, 1e-9);  // reported in degrees
  EXPECT_EQ(s.fault_info().limit, 120.0);
}

TEST_F(SupervisorTest, LimitsAreExclusiveBoundaries) {
  Supervisor s = make();
  // Just inside both limits (1e-9 relative below) is fine.
  EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(theta_v(120.0) * (1 - 1e-9), 9.5), false),
            Fault::kNone);
}

TEST_F(SupervisorTest, OverrunBurstNeedsConsecutiveOverruns) {
  Supervisor s = make(/*overrun_burst=*/4);
  const bool pattern[] = {true, true, true, false, true, true, true};
  for (bool o : pattern) EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(0.0), o), Fault::kNone);
  EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(0.0), true), Fault::kOverrunBurst);
  EXPECT_EQ(s.fault_info().count, 4u);
}

TEST_F(SupervisorTest, ControlChecks) {
  const LawOutcome solved{};
  const LawOutcome limit{.solver_limit = true};
  {
    Supervisor s = make();
    ASSERT_TRUE(s.arm());
    EXPECT_EQ(s.check_control(solved, {kNaN, 0.0}), Fault::kNonFiniteOutput);
  }
  {
    Supervisor s = make();
    ASSERT_TRUE(s.arm());
    const double inf = std::numeric_limits<double>::infinity();
    EXPECT_EQ(s.check_control(solved, {0.0, inf}), Fault::kNonFiniteOutput);
  }
  {
    // A fault the law reports latches as the law gave it, numbers included.
    Supervisor s = make();
    ASSERT_TRUE(s.arm());
    const LawOutcome travel{.fault = {.fault = Fault::kTravelLimit,
                                      .channel = InputChannel::kTheta,
                                      .value = 121.0,
                                      .limit = 120.0}};
    EXPECT_EQ(s.check_control(travel, {0.0, 0.0}), Fault::kTravelLimit);
    EXPECT_EQ(s.fault_info().value, 121.0);
    EXPECT_EQ(s.fault_info().limit, 120.0);
    EXPECT_EQ(s.fault_info().channel, InputChannel::kTheta);
  }
  {
    // qp_iteration_limit_burst = 3: two in a row, a solved sample, then three in a row.
    Supervisor s = make();
    ASSERT_TRUE(s.arm());
    const LawOutcome seq[] = {limit, limit, solved, limit, limit};
    for (const LawOutcome& o : seq) EXPECT_EQ(s.check_control(o, {1.0, 1.0}), Fault::kNone);
    EXPECT_EQ(s.check_control(limit, {1.0, 1.0}), Fault::kQpIterationBurst);
    EXPECT_EQ(s.fault_info().count, 3u);
  }
}

// The scheme's law maps the DMC statuses onto the cycle's outcome: a non-finite measurement is
// the kNonFiniteInput fault, an iteration limit is a solver limit, and the status keeps the
// DmcStatus under its mpc::to_string name.
TEST(SchemeLawTest, MapsDmcStatusesOntoTheCycleOutcome) {
  test::ProportionalScheme nan_in(0.5, 40.0, 10.0, test::SchemeScript{.nonfinite_input_at = 1});
  SchemeLaw law(nan_in);
  mpc::Vec2 u{};
  const LawOutcome a = law.update({0.0, 0.0}, u);
  EXPECT_EQ(a.fault.fault, Fault::kNonFiniteInput);
  EXPECT_EQ(law.status_names()[a.status], "non_finite_input");
  test::ProportionalScheme limited(0.5, 40.0, 10.0, test::SchemeScript{.iteration_limit_from = 1});
  SchemeLaw limited_law(limited);
  const LawOutcome b = limited_law.update({0.0, 0.0}, u);
  EXPECT_TRUE(b.solver_limit);
  EXPECT_EQ(b.fault.fault, Fault::kNone);
  EXPECT_EQ(limited_law.status_names()[b.status], "iteration_limit");
  ASSERT_EQ(law.status_names().size(), static_cast<std::size_t>(mpc::kDmcStatusCount));
  for (int k = 0; k < mpc::kDmcStatusCount; ++k) {
    EXPECT_EQ(law.status_names()[static_cast<std::size_t>(k)],
              mpc::to_string(static_cast<mpc::DmcStatus>(k)));
  }
}

TEST_F(SupervisorTest, WriteChecks) {
  const std::pair<IoStatus, Fault> cases[] = {{IoStatus::kOk, Fault::kNone},
                                              {IoStatus::kSaturated, Fault::kNone},
                                              {IoStatus::kWriteError, Fault::kDaqWriteError},
                                              {IoStatus::kTimeout, Fault::kDaqTimeout}};
  for (const auto& [io, fault] : cases) {
    Supervisor s = make();
    ASSERT_TRUE(s.arm());
    EXPECT_EQ(s.check_write(io, {1.0, 2.0}), fault) << hal::to_string(io);
  }
}

TEST_F(SupervisorTest, StuckNoisyChannelTripsAtExactlyStuckSamples) {
  sensors_.theta_noisy = true;
  Supervisor s = make();
  // stuck_samples = 5: four identical readings, a change, then five identical.
  for (int i = 0; i < 4; ++i)
    EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(0.2), false), Fault::kNone);
  EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(0.2001), false), Fault::kNone);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(0.3), false), Fault::kNone) << i;
  }
  EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(0.3), false), Fault::kSensorStuck);
  EXPECT_EQ(s.fault_info().channel, InputChannel::kTheta);
  EXPECT_EQ(s.fault_info().count, 5u);
  EXPECT_EQ(s.state(), SupervisorState::kFault);  // in SAFE too: known before arming
}

TEST_F(SupervisorTest, StuckNoiseFreeRestingSensorIsNotAFault) {
  // Ideal DAQ, nothing driven: a constant reading is the truth, in SAFE and in ARMED.
  Supervisor s = make();
  for (int i = 0; i < 50; ++i)
    EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(0.2, 0.1), false), Fault::kNone);
  ASSERT_TRUE(s.arm());
  for (int i = 0; i < 50; ++i) {
    EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(0.2, 0.1), false), Fault::kNone);
    // Held below the drive threshold: the joint may legitimately not move.
    EXPECT_EQ(s.check_write(IoStatus::kOk, {0.9 * sensors_.stuck_drive_v, 100.0}), Fault::kNone);
  }
}

TEST_F(SupervisorTest, StuckNoiseFreeThetaTripsWhenDrivenAndNotMoving) {
  Supervisor s = make();
  ASSERT_TRUE(s.arm());
  EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(0.2), false), Fault::kNone);
  EXPECT_EQ(s.check_write(IoStatus::kOk, {2.0 * sensors_.stuck_drive_v, 0.0}), Fault::kNone);
  // Readings under drive: the first counts one, the fifth identical one trips.
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(0.2), false), Fault::kNone) << i;
    EXPECT_EQ(s.check_write(IoStatus::kOk, {-2.0 * sensors_.stuck_drive_v, 0.0}), Fault::kNone);
  }
  EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(0.2), false), Fault::kSensorStuck);
  EXPECT_EQ(s.fault_info().channel, InputChannel::kTheta);
}

TEST_F(SupervisorTest, StuckNoiseFreeVibrationIsNeverWatched) {
  Supervisor s = make();
  ASSERT_TRUE(s.arm());
  double theta = 0.0;
  for (int i = 0; i < 50; ++i) {
    theta += 1e-3;  // the joint moves, the (noise-free) vibration signal is flat
    EXPECT_EQ(s.check_inputs(IoStatus::kOk, inputs(theta, 0.4), false), Fault::kNone);
    EXPECT_EQ(s.check_write(IoStatus::kOk, {5.0, 0.0}), Fault::kNone);
  }
}

TEST_F(SupervisorTest, TripFromOutsideLatchesOnce) {
  Supervisor s = make();
  s.trip({.fault = Fault::kInternalError});
  s.trip({.fault = Fault::kDaqReadError});
  EXPECT_EQ(s.fault(), Fault::kInternalError);
  EXPECT_EQ(s.state(), SupervisorState::kFault);
}

TEST_F(SupervisorTest, BadSettingsThrowNamingTheKey) {
  const auto message = [&](auto mutate) {
    config::SupervisorParams p = params_;
    SensorContext sc = sensors_;
    int burst = 4;
    mutate(p, sc, burst);
    try {
      Supervisor s(p, burst, sc);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  EXPECT_EQ(message([](auto& p, auto&, auto&) { p.stuck_samples = 1; }),
            "supervisor.stuck_samples (1) must be >= 2");
  EXPECT_EQ(message([](auto& p, auto&, auto&) { p.theta_limit_deg = -5.0; }),
            "supervisor.theta_limit_deg (-5) must be > 0");
  EXPECT_EQ(message([](auto& p, auto&, auto&) { p.vibration_limit_v = 0.0; }),
            "supervisor.vibration_limit_v (0) must be > 0");
  EXPECT_EQ(message([](auto& p, auto&, auto&) { p.qp_iteration_limit_burst = 0; }),
            "supervisor.qp_iteration_limit_burst (0) must be >= 1");
  EXPECT_EQ(message([](auto&, auto&, auto& b) { b = 0; }), "loop.overrun_burst (0) must be >= 1");
  EXPECT_EQ(message([](auto&, auto& sc, auto&) { sc.theta_gain_v_per_rad = 0.0; }),
            "plant.potentiometer.gain_v_per_rad (0) must be > 0 for the angle limit");
}

TEST(SensorContextTest, NoiseRuleFollowsTheBackendAndHalfACode) {
  config::Config cfg;
  cfg.plant.potentiometer.gain_v_per_rad = 0.5;
  cfg.daq.backend = "sim";
  cfg.daq.resolution_bits = 16;  // +-10 V: one code = 20 / 65536 V = 305 uV
  cfg.daq.ideal = false;
  cfg.sim.noise.theta_v = 200e-6;   // 0.66 code: noisy
  cfg.sim.noise.strain_v = 100e-6;  // 0.33 code: could hold a code, not noisy
  SensorContext s = sensor_context(cfg);
  EXPECT_EQ(s.theta_gain_v_per_rad, 0.5);
  EXPECT_TRUE(s.theta_noisy);
  EXPECT_FALSE(s.vibration_noisy);

  cfg.daq.ideal = true;  // no codes: any noise makes readings differ
  cfg.sim.noise.theta_v = 0.0;
  cfg.sim.noise.strain_v = 1e-9;
  s = sensor_context(cfg);
  EXPECT_FALSE(s.theta_noisy);
  EXPECT_TRUE(s.vibration_noisy);

  cfg.daq.backend = "comedi";
  cfg.sim.noise.strain_v = 0.0;
  s = sensor_context(cfg);
  EXPECT_TRUE(s.theta_noisy);
  EXPECT_TRUE(s.vibration_noisy);
}

TEST(FaultNamesTest, EveryFaultHasAName) {
  for (int f = 0; f <= static_cast<int>(Fault::kInternalError); ++f) {
    EXPECT_NE(to_string(static_cast<Fault>(f)), "unknown") << f;
  }
  EXPECT_EQ(to_string(Fault::kOverrunBurst), "overrun_burst");
  EXPECT_EQ(to_string(SupervisorState::kArmed), "armed");
}

}  // namespace
}  // namespace flexctl::runtime
