#include "flexctl/app/analyze.hpp"

#include <spdlog/spdlog.h>

#include <string>

#include "flexctl/app/setup.hpp"

namespace flexctl::app {

mpc::AnalysisResult analyze_tuning(const config::Config& cfg, const hal::BeamModel& plant,
                                   mpc::SchemeKind kind, const mpc::PlantStepModels& models) {
  mpc::ControllerParams params = cfg.controller;
  params.scheme = kind;
  const double ts = period_s(cfg);
  const hal::ZohPlant z = hal::discretise_zoh(plant.A(), plant.B(), ts);
  const mpc::DiscretePlant dp{z.Ad, z.Bd, plant.C(), plant.tip_row()};
  const mpc::ObserverSetup observer = observer_setup(cfg, models);
  return mpc::analyze(params, models, ts, dp, observer.realization, observer);
}

void check_stability(const config::Config& cfg, const hal::BeamModel& plant, mpc::SchemeKind kind,
                     const mpc::PlantStepModels& models, bool force) {
  const mpc::AnalysisResult r = analyze_tuning(cfg, plant, kind, models);
  if (r.stable) {
    spdlog::debug("{}: predicted closed-loop spectral radius {:.6f}", mpc::to_string(kind),
                  r.spectral_radius);
    return;
  }
  const std::string what =
      std::string(mpc::to_string(kind)) + " with this tuning is predicted unstable: closed-loop " +
      "spectral radius " + fmt::format("{:.6g}", r.spectral_radius) +
      " >= 1 (flexctl analyze --scheme " + std::string(mpc::to_string(kind)) +
      " shows the poles; look at controller.move_suppression, output_weight and the horizons)";
  if (models.identified) {
    // The analysed loop is then the realisation's, which fits noise into modes near Nyquist
    // that the FIR controller does not have (a 48 Hz pole at |p| = 1.002 on the identified
    // lab-rig model, while 120 s of simulation with the same model stays bounded): advisory.
    spdlog::warn(
        "{} (identified models: the realisation is approximate, so this is not a "
        "refusal; check flexctl simulate --model)",
        what);
    return;
  }
  if (!force) throw UnstableTuningError(what + "; --force arms it anyway");
  spdlog::warn("{}; armed because of --force", what);
}

}  // namespace flexctl::app
