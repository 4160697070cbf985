// The stability verdict on identified models against the exact one (issue 17): for 5 identify
// seeds on each preset and a bank of tunings, some of them unstable on the exact models, the
// verdict on the identified models must agree with the exact-model analysis on every unstable
// tuning and on at least 90 % of the stable ones, and no unstable tuning may pass
// check_stability without --force. "unknown" counts as agreement on an unstable tuning (it
// refuses just the same) and as a miss on a stable one.

#include <gtest/gtest.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "../support/identify_on_sim.hpp"
#include "flexctl/app/analyze.hpp"
#include "flexctl/app/identify.hpp"
#include "flexctl/app/setup.hpp"
#include "flexctl/config/config.hpp"
#include "flexctl/config/model_file.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/hal/sim_daq.hpp"

namespace flexctl {
namespace {

/// The acceptance bound on the stable tunings.
constexpr double kStableAgreementFraction = 0.9;
constexpr int kSeeds = 5;

struct Tuning {
  const char* set;  ///< one override, or "" for the preset's own tuning
  mpc::SchemeKind scheme;
};

// The shipped tunings of every scheme, and single settings away from them; the unstable ones are
// those of the stability-gate test (tests/daemon/app/analyze_test.cpp) and their neighbours.
const Tuning kBank[] = {
    {"", mpc::SchemeKind::kNC},
    {"", mpc::SchemeKind::kMC},
    {"", mpc::SchemeKind::kPC},
    {"", mpc::SchemeKind::kMP},
    {"", mpc::SchemeKind::kMIMO},
    {"controller.move_suppression.motor=0.5", mpc::SchemeKind::kMP},
    {"controller.prediction_horizon.vibration=20", mpc::SchemeKind::kMP},
    {"controller.move_suppression.motor=1", mpc::SchemeKind::kMP},
    {"controller.move_suppression.pzt=0.001", mpc::SchemeKind::kMP},
    {"controller.move_horizon.motor=1", mpc::SchemeKind::kMP},
    {"controller.prediction_horizon.vibration=4", mpc::SchemeKind::kMP},
    {"controller.output_weight.vibration=1", mpc::SchemeKind::kMC},
    {"controller.output_weight.vibration=0.3", mpc::SchemeKind::kMP},
    {"controller.prediction_horizon.vibration=6", mpc::SchemeKind::kMP},
};

config::Config load(const std::string& preset, const std::string& set, std::uint64_t seed) {
  config::LoadRequest req;
  req.preset = preset;
  if (!std::string(set).empty()) req.overrides.push_back(set);
  req.overrides.push_back("sim.seed=" + std::to_string(seed));
  return config::load(req);
}

/// Models identified on the simulated rig of `cfg` through the loop, read back as `run` reads
/// them.
mpc::PlantStepModels identify(const config::Config& cfg, const hal::BeamModel& plant) {
  const std::filesystem::path file =
      std::filesystem::path(::testing::TempDir()) /
      ("verdict_bank_" + cfg.preset + "_" + std::to_string(cfg.sim.seed) + ".yaml");
  testing_support::identify_on_sim(cfg, plant, file);
  return app::step_models_for(cfg, plant, file.string(), false);
}

TEST(VerdictBank, IdentifiedVerdictsAgreeWithTheExactOnes) {
  for (const char* preset : {"paper-simulation", "lab-rig"}) {
    const config::Config base = load(preset, "", 1);
    const hal::BeamModel plant(base.plant);
    const mpc::PlantStepModels exact = app::step_models_for(base, plant, "", false);
    std::vector<bool> unstable;
    int n_unstable = 0;
    for (const Tuning& t : kBank) {
      const app::TuningAnalysis a =
          app::analyze_tuning(load(preset, t.set, 1), plant, t.scheme, exact);
      ASSERT_NE(a.verdict, app::StabilityVerdict::kUnknown) << preset << " " << t.set;
      unstable.push_back(a.verdict == app::StabilityVerdict::kUnstable);
      n_unstable += unstable.back() ? 1 : 0;
    }
    EXPECT_GE(n_unstable, 4) << preset << ": the bank needs unstable tunings to test";
    int stable_total = 0;
    int stable_agree = 0;
    for (int seed = 1; seed <= kSeeds; ++seed) {
      const config::Config cfg = load(preset, "", static_cast<std::uint64_t>(seed));
      const mpc::PlantStepModels identified = identify(cfg, plant);
      for (std::size_t i = 0; i < std::size(kBank); ++i) {
        const config::Config tc = load(preset, kBank[i].set, static_cast<std::uint64_t>(seed));
        const app::TuningAnalysis a = app::analyze_tuning(tc, plant, kBank[i].scheme, identified);
        const std::string what = std::string(preset) + " seed " + std::to_string(seed) + " " +
                                 std::string(mpc::to_string(kBank[i].scheme)) + " " + kBank[i].set +
                                 ": verdict " + app::to_string(a.verdict) + " radius " +
                                 std::to_string(a.result.spectral_radius) + " " + a.why;
        if (unstable[i]) {
          EXPECT_NE(a.verdict, app::StabilityVerdict::kStable) << what;
          EXPECT_THROW(app::check_stability(tc, plant, kBank[i].scheme, identified, false),
                       app::UnstableTuningError)
              << what;
        } else {
          ++stable_total;
          if (a.verdict == app::StabilityVerdict::kStable) ++stable_agree;
        }
        std::printf("%s\n", what.c_str());
      }
    }
    EXPECT_GE(stable_agree, kStableAgreementFraction * stable_total)
        << preset << ": " << stable_agree << " of " << stable_total << " stable tunings agree";
  }
}

}  // namespace
}  // namespace flexctl
