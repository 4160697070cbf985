// The stability gate before arming (issue 5): tunings near the shipped defaults whose predicted
// closed loop is unstable are caught by the analysis, `run` refuses them with exit code 2 unless
// --force, and `analyze --json` reports the verdict. The analysis itself is checked against the
// FIR scheme and a log decrement in tests/mpc/analysis_test.cpp.
#include "flexctl/app/analyze.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "flexctl/app/setup.hpp"
#include "flexctl/config/config.hpp"
#include "support/command.hpp"

namespace flexctl::app {
namespace {

config::Config load(const std::string& preset, const std::vector<std::string>& sets = {}) {
  config::LoadRequest req;
  req.preset = preset;
  req.overrides = sets;
  return config::load(req);
}

mpc::AnalysisResult analyze(const config::Config& cfg, mpc::SchemeKind k) {
  const hal::BeamModel plant(cfg.plant);
  const mpc::PlantStepModels models =
      exact_step_models(plant, period_s(cfg), model_length_samples(cfg));
  return analyze_tuning(cfg, plant, k, models).result;
}

struct Tuning {
  const char* preset;
  const char* set;
  mpc::SchemeKind scheme;
};

// One setting away from a shipped preset, each predicted unstable: heavier motor move
// suppression and a single motor move starve the angle loop of the damping the PZT loop's
// decentralised action takes away; nearly free PZT moves, a short vibration horizon and the
// unscaled strain-gauge weight overdrive a mode.
constexpr Tuning kUnstable[] = {
    {"paper-simulation", "controller.move_suppression.motor=1", mpc::SchemeKind::kMP},
    {"paper-simulation", "controller.move_suppression.pzt=0.001", mpc::SchemeKind::kMP},
    {"paper-simulation", "controller.move_horizon.motor=1", mpc::SchemeKind::kMP},
    {"paper-simulation", "controller.prediction_horizon.vibration=4", mpc::SchemeKind::kMP},
    {"lab-rig", "controller.prediction_horizon.vibration=4", mpc::SchemeKind::kMP},
    {"lab-rig", "controller.output_weight.vibration=1", mpc::SchemeKind::kMC},
};

TEST(StabilityGate, EveryShippedDefaultIsPredictedStable) {
  for (const char* preset : {"paper-simulation", "lab-rig"}) {
    const config::Config cfg = load(preset);
    for (const mpc::SchemeKind k :
         {mpc::SchemeKind::kNC, mpc::SchemeKind::kMC, mpc::SchemeKind::kPC, mpc::SchemeKind::kMP,
          mpc::SchemeKind::kMIMO}) {
      const mpc::AnalysisResult r = analyze(cfg, k);
      EXPECT_TRUE(r.stable) << preset << " " << mpc::to_string(k) << " radius "
                            << r.spectral_radius;
    }
  }
}

TEST(StabilityGate, TuningsNearTheDefaultsThatAreUnstableAreCaught) {
  for (const Tuning& t : kUnstable) {
    const config::Config cfg = load(t.preset, {t.set});
    const mpc::AnalysisResult r = analyze(cfg, t.scheme);
    EXPECT_FALSE(r.stable) << t.preset << " " << t.set;
    EXPECT_GT(r.spectral_radius, 1.0) << t.preset << " " << t.set;
    const hal::BeamModel plant(cfg.plant);
    const mpc::PlantStepModels models =
        exact_step_models(plant, period_s(cfg), model_length_samples(cfg));
    EXPECT_THROW(check_stability(cfg, plant, t.scheme, models, false), UnstableTuningError)
        << t.preset << " " << t.set;
    EXPECT_NO_THROW(check_stability(cfg, plant, t.scheme, models, true));
  }
}

using Result = flexctl::test::CommandResult;

Result run(const std::string& args) {
  return flexctl::test::run_command(std::string(FLEXCTL_BINARY) + " " + args + " 2>&1");
}

TEST(StabilityGate, RunRefusesAnUnstableTuningWithExitCode2UnlessForced) {
  const std::string tuning =
      "--preset paper-simulation --set controller.move_suppression.pzt=0.001 ";
  const Result refused = run("run --scheme MP --duration 0.2 " + tuning);
  EXPECT_EQ(refused.code, 2) << refused.out;
  EXPECT_NE(refused.out.find("predicted unstable"), std::string::npos) << refused.out;
  EXPECT_NE(refused.out.find("--force"), std::string::npos) << refused.out;
  // Forced, it arms (0.2 s is too short to diverge far enough to trip the supervisor).
  const Result forced = run("run --scheme MP --duration 0.2 --force " + tuning);
  EXPECT_EQ(forced.code, 0) << forced.out;
  EXPECT_NE(forced.out.find("armed because of --force"), std::string::npos) << forced.out;
}

TEST(StabilityGate, AnalyzeJsonReportsTheVerdictAndTheDominantVibration) {
  const Result bad =
      run("analyze --json --scheme MP --preset paper-simulation "
          "--set controller.move_suppression.pzt=0.001");
  EXPECT_EQ(bad.code, 0) << bad.out;
  EXPECT_NE(bad.out.find("\"stable\":false"), std::string::npos) << bad.out;
  const Result good = run("analyze --json --scheme MP");
  EXPECT_EQ(good.code, 0) << good.out;
  EXPECT_NE(good.out.find("\"stable\":true"), std::string::npos) << good.out;
  EXPECT_NE(good.out.find("\"vibration\":{\"freq_hz\":"), std::string::npos) << good.out;
  EXPECT_NE(good.out.find("\"damped_freq_hz\":"), std::string::npos) << good.out;
  EXPECT_NE(good.out.find("\"natural_freq_hz\":"), std::string::npos) << good.out;
  EXPECT_NE(good.out.find("\"poles\":[{\"re\":"), std::string::npos) << good.out;
  // The rigid-body offset is listed apart, with its cause.
  EXPECT_NE(good.out.find("\"marginal_poles\":[{\"re\":1,\"im\":0,\"cause\":\"integrator"),
            std::string::npos)
      << good.out;
  // lab-rig (the default preset) ships the observer correction, and it is the loop analysed.
  EXPECT_NE(good.out.find("\"correction_modelled\":\"observer\""), std::string::npos) << good.out;
  EXPECT_NE(good.out.find("\"observers\":1"), std::string::npos) << good.out;
  const Result bias = run("analyze --json --scheme MP --preset paper-simulation");
  EXPECT_NE(bias.out.find("\"correction_modelled\":\"bias\""), std::string::npos) << bias.out;
  EXPECT_NE(bias.out.find("\"observers\":0"), std::string::npos) << bias.out;
}

// simulate sets beside each preset the paper's table of the setting it models: Table 4 for the
// simulation, Table 5 for the experiment; a configuration that differs from its preset is told
// so in one line. A 1 s run has no [14, 15] s window: null, not 0.
TEST(SimulateCli, SetsThePapersTableOfThePresetBesideTheResults) {
  const Result sim = run("simulate --scheme NC --duration 1 --json --preset paper-simulation");
  EXPECT_EQ(sim.code, 0) << sim.out;
  EXPECT_NE(sim.out.find("\"paper\":{\"table\":\"Table 4 (simulation)\",\"tip_max_mm\":7.85,"),
            std::string::npos)
      << sim.out;
  EXPECT_NE(sim.out.find("\"tip_max_14_15_mm\":null"), std::string::npos) << sim.out;
  EXPECT_EQ(sim.out.find("\"note\""), std::string::npos) << sim.out;
  const Result rig = run("simulate --scheme MP --duration 1 --json --preset lab-rig");
  EXPECT_NE(rig.out.find("\"paper\":{\"table\":\"Table 5 (experiment)\",\"tip_max_mm\":0.6,"
                         "\"damping_ratio_pct\":3.42}"),
            std::string::npos)
      << rig.out;
  const Result custom =
      run("simulate --scheme NC --duration 1 --preset lab-rig --set motion.setpoint_deg=30");
  EXPECT_EQ(custom.code, 0) << custom.out;
  EXPECT_NE(custom.out.find("Table 5 (experiment)"), std::string::npos) << custom.out;
  EXPECT_NE(custom.out.find("note: custom configuration (1 setting differs from preset lab-rig: "
                            "motion.setpoint_deg)"),
            std::string::npos)
      << custom.out;
}

// `simulate --out` writes the paper-style figures (Figs. 6-13) through tools/plot_simulation.py;
// the CSVs carry '#' comment lines before the header, which the script must skip.
TEST(SimulateCli, OutWritesTelemetryAndTheFigures) {
  char tmpl[] = "/tmp/flexctl-simulate-out-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  const Result r = run("simulate --scheme all --duration 2 --out " + dir);
  EXPECT_EQ(r.code, 0) << r.out;
  for (const char* f :
       {"telemetry_NC.csv", "trace_MP.csv", "fig_MP.png", "fig_MC.png", "fig_tip_all.png"}) {
    EXPECT_TRUE(std::filesystem::is_regular_file(dir + "/" + f)) << f << "\n" << r.out;
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace flexctl::app
