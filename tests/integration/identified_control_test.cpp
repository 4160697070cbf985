// Closed loop on the simulated lab rig with the step models flexctl identify finds there,
// against the same loop on the exact ZOH step models: the identified model must keep most of
// the NC -> MP vibration reduction. The models go through a model file and step_models_for(),
// as `simulate --model` loads them.

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <optional>

#include "../support/identify_on_sim.hpp"
#include "flexctl/app/identify.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/app/simulate.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/config/model_file.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/sim_daq.hpp"

namespace flexctl {
namespace {

/// The acceptance bound: at least 80 % of the exact model's NC -> MP reduction.
constexpr double kKeptReductionFraction = 0.8;
/// Simulated seconds per closed-loop run: the metric window is [14 s, 15 s].
constexpr double kDurationS = 20.0;

TEST(IdentifiedControl, MpOnTheIdentifiedModelKeepsMostOfTheVibrationReduction) {
  config::LoadRequest req;
  req.preset = "lab-rig";
  const config::Config cfg = config::load(req);
  const hal::BeamModel plant(cfg.plant);

  // Identify on the simulated rig, through the loop, in stepped time.
  const std::filesystem::path file =
      std::filesystem::path(::testing::TempDir()) / "identified_control_test_model.yaml";
  testing_support::identify_on_sim(cfg, plant, file);

  const mpc::PlantStepModels exact = app::step_models_for(cfg, plant, "", false);
  const mpc::PlantStepModels identified = app::step_models_for(cfg, plant, file.string(), false);

  const auto tip = [&](const mpc::PlantStepModels& m, mpc::SchemeKind k) {
    const app::SimulationResult r = app::simulate(cfg, plant, m, k, kDurationS);
    EXPECT_FALSE(r.faulted) << mpc::to_string(k) << ": " << r.fault;
    EXPECT_TRUE(r.metrics.tip_max_14_15_mm.has_value()) << mpc::to_string(k);
    return r.metrics.tip_max_14_15_mm.value_or(0.0);
  };
  const double nc_exact = tip(exact, mpc::SchemeKind::kNC);
  const double mp_exact = tip(exact, mpc::SchemeKind::kMP);
  const double nc_id = tip(identified, mpc::SchemeKind::kNC);
  const double mp_id = tip(identified, mpc::SchemeKind::kMP);
  // Reduction = the fraction of NC's residual vibration that MP removes. The baseline is NC on
  // the exact models for both: NC's window maximum is a lightly damped mode excited by the move
  // and by sensor noise through the theta loop, so it scatters with the noise seed (exact
  // models, seeds 1-5: 0.13-0.30 mm) and comes out lower on the identified models (0.05-0.13
  // mm), while MP stays at 0.02-0.04 mm on either. Dividing by NC on the identified models
  // would score the baseline's luck, not MP's model; that figure is printed too.
  const double red_exact = 1.0 - mp_exact / nc_exact;
  const double red_id = 1.0 - mp_id / nc_exact;
  const double red_id_own_nc = 1.0 - mp_id / nc_id;
  std::printf(
      "max |tip| over 14-15 s: exact models NC %.4f mm, MP %.4f mm; identified models NC %.4f "
      "mm, MP %.4f mm\nNC -> MP reduction: exact %.1f %%, identified %.1f %% (kept %.1f %% of the "
      "exact reduction); against NC on the identified models %.1f %%\n",
      nc_exact, mp_exact, nc_id, mp_id, 100 * red_exact, 100 * red_id, 100 * red_id / red_exact,
      100 * red_id_own_nc);
  RecordProperty("reduction_exact_pct", std::to_string(100 * red_exact));
  RecordProperty("reduction_identified_pct", std::to_string(100 * red_id));

  ASSERT_GT(red_exact, 0.5);  // the exact MP really removes vibration: the check can fail
  EXPECT_GE(red_id, kKeptReductionFraction * red_exact);
  std::filesystem::remove(file);
}

}  // namespace
}  // namespace flexctl
