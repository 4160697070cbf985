// Closed loop on the simulated rig in stepped time: the paper's schemes on the paper's plant,
// asserting behaviour (settling, residual vibration, the allocation contract), never wall time.

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

#include "flexctl/app/setup.hpp"
#include "flexctl/app/simulate.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "support/alloc_counter.hpp"

namespace flexctl {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

config::Config preset(const std::string& name) {
  config::LoadRequest req;
  req.preset = name;
  return config::load(req);
}

class PaperSimulation : public ::testing::Test {
 protected:
  void SetUp() override {
    cfg_ = preset("paper-simulation");
    plant_ = std::make_unique<hal::BeamModel>(cfg_.plant);
    models_ = app::exact_step_models(*plant_, app::period_s(cfg_), app::model_length_samples(cfg_));
  }
  app::SimulationResult run(mpc::SchemeKind k, double duration_s = 20.0) {
    return app::simulate(cfg_, *plant_, models_, k, duration_s);
  }
  config::Config cfg_;
  std::unique_ptr<hal::BeamModel> plant_;
  mpc::PlantStepModels models_;
};

TEST_F(PaperSimulation, NcReachesTheSetpointWithinOnePercentAndHolds) {
  const app::SimulationResult r = run(mpc::SchemeKind::kNC);
  ASSERT_FALSE(r.faulted) << r.fault;
  ASSERT_TRUE(r.metrics.rotation_time_s.has_value());
  const double tol_deg = 0.01 * cfg_.motion.setpoint_deg;
  // Hold: every sub-step of the last 5 s within 1 % (the vibration rides on the hub angle).
  const auto& t = r.trace;
  for (std::size_t i = 0; i < t.t_s.size(); ++i) {
    if (t.t_s[i] >= 15.0) {
      ASSERT_NEAR(t.theta_deg[i], cfg_.motion.setpoint_deg, tol_deg) << "t = " << t.t_s[i];
    }
  }
  EXPECT_NEAR(r.metrics.theta_final_deg, cfg_.motion.setpoint_deg, tol_deg);
}

TEST_F(PaperSimulation, MpLeavesLessThanTenPercentOfNcResidualVibration) {
  const app::SimulationResult nc = run(mpc::SchemeKind::kNC);
  const app::SimulationResult mp = run(mpc::SchemeKind::kMP);
  ASSERT_TRUE(nc.metrics.tip_max_14_15_mm && mp.metrics.tip_max_14_15_mm);
  ASSERT_GT(*nc.metrics.tip_max_14_15_mm, 1.0);  // NC really vibrates: the check can fail
  EXPECT_LT(*mp.metrics.tip_max_14_15_mm, 0.1 * *nc.metrics.tip_max_14_15_mm);
  EXPECT_NEAR(mp.metrics.theta_final_deg, cfg_.motion.setpoint_deg,
              0.01 * cfg_.motion.setpoint_deg);
}

TEST_F(PaperSimulation, EverySchemeGivesFiniteMovesAndTheUnconstrainedStatus) {
  for (const mpc::SchemeKind k : {mpc::SchemeKind::kNC, mpc::SchemeKind::kMC, mpc::SchemeKind::kPC,
                                  mpc::SchemeKind::kMP, mpc::SchemeKind::kMIMO}) {
    const app::SimulationResult r = run(k, 5.0);
    ASSERT_FALSE(r.faulted) << mpc::to_string(k) << ": " << r.fault;
    for (const auto& s : r.samples) {
      ASSERT_TRUE(std::isfinite(s.u_applied[0]) && std::isfinite(s.u_applied[1]))
          << mpc::to_string(k);
    }
    EXPECT_EQ(r.dmc_status_counts[static_cast<std::size_t>(mpc::DmcStatus::kUnconstrained)],
              r.samples.size())
        << mpc::to_string(k);
  }
}

// The runner's timing contract: u(t_k) acts from t_k on (no extra sample of delay), so the hub
// already turns during the first sub-step after the first nonzero move.
TEST_F(PaperSimulation, MovesActWithoutDelayAndAreHeldForOnePeriod) {
  const app::SimulationResult r = run(mpc::SchemeKind::kNC, 0.05);
  ASSERT_GE(r.samples.size(), 3u);
  ASSERT_GT(std::abs(r.samples[0].u_applied[0]), 0.0);  // the PDT asks for motion at once
  const auto substeps = static_cast<std::size_t>(cfg_.loop.period_ms / cfg_.sim.substep_ms);
  // Trace entry 0 is t = 0; entries 1..substeps are the first period, under u(t_0).
  EXPECT_GT(std::abs(r.trace.theta_deg[1]), 0.0);
  for (std::size_t i = 1; i <= substeps; ++i) {
    EXPECT_EQ(r.trace.v_m_v[i], r.samples[0].u_applied[0]) << i;
  }
}

// Issue 5: on the lab rig (constraints on) the outputs the controllers ask for, not only those
// the amplifiers apply, stay within the amplifier limits in every scheme, and the constrained
// path really runs. The negative control shows the check can fail: with the constraints off the
// PZT controller asks for more than its amplifier gives.
TEST(LabRigConstraints, CommandedOutputsStayWithinTheAmplifierLimitsInEveryScheme) {
  const config::Config cfg = preset("lab-rig");
  ASSERT_TRUE(cfg.controller.constraints.enabled);
  const hal::BeamModel plant(cfg.plant);
  const mpc::PlantStepModels models =
      app::exact_step_models(plant, app::period_s(cfg), app::model_length_samples(cfg));
  const double vm_max = cfg.amplifiers.motor.limit_v;
  const double vp_max = cfg.amplifiers.pzt.limit_v;
  std::uint64_t constrained_total = 0;
  for (const mpc::SchemeKind k : {mpc::SchemeKind::kNC, mpc::SchemeKind::kMC, mpc::SchemeKind::kPC,
                                  mpc::SchemeKind::kMP, mpc::SchemeKind::kMIMO}) {
    const app::SimulationResult r = app::simulate(cfg, plant, models, k, 15.0);
    ASSERT_FALSE(r.faulted) << mpc::to_string(k) << ": " << r.fault;
    for (const runtime::CycleRecord& s : r.samples) {
      ASSERT_LE(std::abs(s.u_cmd[0]), vm_max) << mpc::to_string(k) << " t " << s.t_s;
      ASSERT_LE(std::abs(s.u_cmd[1]), vp_max) << mpc::to_string(k) << " t " << s.t_s;
    }
    EXPECT_EQ(r.dmc_status_counts[static_cast<std::size_t>(mpc::DmcStatus::kIterationLimit)], 0u)
        << mpc::to_string(k);
    EXPECT_LE(r.max_qp_iterations, cfg.controller.constraints.max_iterations);
    constrained_total +=
        r.dmc_status_counts[static_cast<std::size_t>(mpc::DmcStatus::kConstrained)];
    if (k == mpc::SchemeKind::kMP) {
      EXPECT_GT(r.dmc_status_counts[static_cast<std::size_t>(mpc::DmcStatus::kConstrained)], 0u);
    }
  }
  EXPECT_GT(constrained_total, 0u);

  config::Config off = cfg;
  off.controller.constraints.enabled = false;
  const app::SimulationResult r = app::simulate(off, plant, models, mpc::SchemeKind::kMP, 15.0);
  double vp_cmd = 0.0;
  for (const runtime::CycleRecord& s : r.samples) vp_cmd = std::max(vp_cmd, std::abs(s.u_cmd[1]));
  EXPECT_GT(vp_cmd, vp_max);
}

// Allocation contract of every scheme (issues 4, 5): 10,000 updates + commits on both presets.
// The joint angle is held 100 deg short of the setpoint (the motor asks for more than 24 V) and
// the vibration signal is a +-0.5 V square wave of period 1 s (the PZT asks for more than 200 V),
// so on lab-rig every scheme runs into its amplifier limits: the constrained path (QP, warm
// starts) is counted to have run.
TEST(SchemeAllocations, TenThousandUpdatesOfEverySchemeAllocateNothing) {
  ASSERT_TRUE(test::allocation_counter_works());
  for (const char* name : {"paper-simulation", "lab-rig"}) {
    const config::Config cfg = preset(name);
    const hal::BeamModel plant(cfg.plant);
    const mpc::PlantStepModels models =
        app::exact_step_models(plant, app::period_s(cfg), app::model_length_samples(cfg));
    for (const mpc::SchemeKind k :
         {mpc::SchemeKind::kNC, mpc::SchemeKind::kMC, mpc::SchemeKind::kPC, mpc::SchemeKind::kMP,
          mpc::SchemeKind::kMIMO}) {
      auto scheme = app::build_scheme(cfg, k, models);
      scheme->reset({0.0, 0.0}, {0.0, 0.0});
      mpc::Vec2 u{};
      std::uint64_t allocations = 0;
      std::array<int, mpc::kDmcStatusCount> statuses{};
      const double theta_short_v =
          cfg.plant.potentiometer.gain_v_per_rad * (cfg.motion.setpoint_deg - 100.0) * kDegToRad;
      {
        test::AllocationCounter counter;
        for (int i = 0; i < 10000; ++i) {
          const mpc::Vec2 y{theta_short_v + 1e-4 * (i % 97),
                            ((i / 50) % 2 == 0 ? 0.5 : -0.5) + 1e-5 * (i % 13)};
          ++statuses[static_cast<std::size_t>(scheme->update(y, u))];
          scheme->commit(u);
        }
        allocations = counter.count();
      }
      EXPECT_EQ(allocations, 0u) << name << " " << mpc::to_string(k);
      const int constrained = statuses[static_cast<std::size_t>(mpc::DmcStatus::kConstrained)];
      if (cfg.controller.constraints.enabled) {
        EXPECT_GT(constrained, 1000) << name << " " << mpc::to_string(k);
      } else {
        EXPECT_EQ(constrained, 0) << name << " " << mpc::to_string(k);
      }
    }
  }
}

}  // namespace
}  // namespace flexctl
