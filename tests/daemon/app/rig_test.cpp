// The rig a command opens: on the sim a truth probe that reports the plant's state in the
// record's units, on hardware none; and the loop options every run starts from.

#include "flexctl/app/rig.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <stdexcept>

#include "flexctl/config/config.hpp"
#include "flexctl/hal/sim_daq.hpp"

namespace flexctl::app {
namespace {

config::Config lab_rig(std::vector<std::string> overrides = {}) {
  config::LoadRequest req;
  req.preset = "lab-rig";
  req.overrides = std::move(overrides);
  return config::load(req);
}

TEST(RigTest, TheSimulatedRigHasAProbeOfThePlantTruthInDegreesAndMillimetres) {
  const config::Config cfg = lab_rig();
  const hal::BeamModel plant(cfg.plant);
  Rig rig = open_rig(cfg, plant, false);
  ASSERT_NE(rig.truth, nullptr);
  hal::DaqInputs in;
  hal::DaqOutputs applied;
  for (int k = 0; k < 30; ++k) {  // drive the hub so angle and tip move off zero
    (void)rig.daq->read(in);
    (void)rig.daq->write({.v_m_v = 5.0, .v_p_v = 0.0}, applied);
  }
  (void)rig.daq->read(in);
  const auto& sim = dynamic_cast<const hal::SimDaq&>(*rig.daq);  // the test may look behind it
  const hal::PlantTruth t = sim.truth();
  const runtime::TruthSample s = rig.truth->sample();
  EXPECT_NE(t.theta_rad, 0.0);
  EXPECT_DOUBLE_EQ(s.theta_deg, t.theta_rad * 180.0 / std::numbers::pi);
  EXPECT_DOUBLE_EQ(s.tip_mm, t.tip_m * 1e3);
}

TEST(RigTest, RunOptionsCarryTheProbeAndTheHeaderOfTheRun) {
  const config::Config cfg = lab_rig({"motion.setpoint_deg=30"});
  const hal::BeamModel plant(cfg.plant);
  const Rig rig = open_rig(cfg, plant, false);
  const runtime::RunOptions ro =
      run_options(cfg, rig, runtime::LoopMode::kStepped, "flexctl run MP (test)", true);
  EXPECT_EQ(ro.truth, rig.truth.get());
  EXPECT_TRUE(ro.telemetry.theta_is_truth);
  EXPECT_EQ(ro.mode, runtime::LoopMode::kStepped);
  EXPECT_EQ(ro.telemetry.title, "flexctl run MP (test)");
  EXPECT_EQ(ro.telemetry.config_summary,
            "preset lab-rig, rig " + cfg.rig_name + ", setpoint 30 deg");
  const runtime::RunOptions plan = run_options(cfg, rig, runtime::LoopMode::kStepped, "id", false);
  EXPECT_EQ(plan.telemetry.config_summary.find("setpoint"), std::string::npos);
}

TEST(RigTest, AComediDeviceThatIsNotThereIsAConfigurationError) {
  const config::Config cfg = lab_rig({"daq.backend=comedi", "daq.device=/nonexistent/comedi0"});
  const hal::BeamModel plant(cfg.plant);
  try {
    (void)open_rig(cfg, plant, false);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/comedi0"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace flexctl::app
