#include <complex>
#include <cstdio>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "flexctl/app/analyze.hpp"
#include "flexctl/app/commands.hpp"
#include "flexctl/app/json.hpp"
#include "flexctl/app/setup.hpp"

namespace flexctl::app {

namespace {

void mode_json(JsonWriter& j, const std::optional<mpc::VibrationMode>& m) {
  if (!m) {
    j.null();
    return;
  }
  j.begin_object().key("freq_hz").value(m->freq_hz).key("damping_pct").value(m->damping_pct);
  j.key("re").value(m->pole.real()).key("im").value(m->pole.imag()).end_object();
}

void print_mode(const char* what, const std::optional<mpc::VibrationMode>& m) {
  if (!m) {
    std::printf("%-28s none above %.1f Hz\n", what, mpc::kVibrationMinFreqHz);
    return;
  }
  std::printf("%-28s %.4f Hz, damping %.3f %% (|p| = %.6f)\n", what, m->freq_hz, m->damping_pct,
              std::abs(m->pole));
}

}  // namespace

int cmd_analyze(const config::Config& cfg, const AnalyzeOptions& opt) {
  const mpc::SchemeKind kind = mpc::parse_scheme(opt.scheme);
  const hal::BeamModel plant(cfg.plant);
  const bool identified = !opt.model_path.empty();
  const mpc::PlantStepModels models = step_models_for(cfg, plant, opt.model_path);
  const mpc::AnalysisResult r = analyze_tuning(cfg, plant, kind, models);
  const std::string configured(mpc::to_string(cfg.controller.correction));
  // The slope correction's ramp filter is not in the loop; it is analysed with the bias.
  const char* modelled = r.observers > 0 ? "observer" : "bias";

  if (opt.json) {
    JsonWriter j;
    j.begin_object().key("scheme").value(mpc::to_string(kind));
    j.key("model").value(identified ? opt.model_path : std::string("exact"));
    j.key("stable").value(r.stable).key("spectral_radius").value(r.spectral_radius);
    j.key("exact_models").value(r.exact_models);
    j.key("correction_modelled").value(modelled).key("correction_configured").value(configured);
    j.key("observers").value(static_cast<long long>(r.observers));
    j.key("estimator_spectral_radius").value(r.estimator_spectral_radius);
    auto poles = [&](const char* name, const std::vector<std::complex<double>>& ps) {
      j.key(name).begin_array();
      for (const auto& p : ps) {
        j.begin_object().key("re").value(p.real()).key("im").value(p.imag()).end_object();
      }
      j.end_array();
    };
    poles("poles", r.poles);
    poles("nominal_poles", r.nominal_poles);
    // DESIGN.md section 7's "vibration": the pole pair that dominates the tip response.
    j.key("vibration");
    mode_json(j, r.dominant_vibration);
    j.key("least_damped");
    mode_json(j, r.vibration);
    j.end_object();
    std::cout << j.str() << "\n";
    return kExitOk;
  }

  std::printf("flexctl analyze: preset %s, scheme %s, Ts %g ms, %s step models\n",
              cfg.preset.c_str(), std::string(mpc::to_string(kind)).c_str(), cfg.loop.period_ms,
              identified ? opt.model_path.c_str() : "exact ZOH");
  std::printf("%-28s %s (spectral radius %.6f%s)\n", "closed loop",
              r.stable ? "stable" : "UNSTABLE", r.spectral_radius,
              r.exact_models ? ", nominal poles of the exact models" : "");
  std::printf("%-28s %s", "correction in the loop", modelled);
  if (r.observers > 0) {
    std::printf(" (%d controller(s), estimator spectral radius %.6f)", r.observers,
                r.estimator_spectral_radius);
  }
  std::printf("\n");
  print_mode("dominant vibration", r.dominant_vibration);
  print_mode("least damped vibration", r.vibration);
  // With exact models the full spectrum also holds the open-loop plant poles (the rigid z = 1
  // among them) that no controller moves; the verdict is on the nominal loop.
  const auto& listed = r.exact_models ? r.nominal_poles : r.poles;
  std::printf("%-28s %zu of %zu (largest |p| first):\n", r.exact_models ? "nominal poles" : "poles",
              listed.size(), r.poles.size());
  const std::size_t shown = listed.size() < 12 ? listed.size() : 12;
  for (std::size_t i = 0; i < shown; ++i) {
    const auto& p = listed[i];
    std::printf("  %+.6f %+.6fi  |p| %.6f\n", p.real(), p.imag(), std::abs(p));
  }
  if (identified) {
    std::printf(
        "note: with identified models the loop is that of their realisation, whose noise-fitted "
        "modes near Nyquist can sit on the unit circle where the FIR controller has none; "
        "confirm with flexctl simulate --model\n");
  }
  if (cfg.controller.correction == mpc::Correction::kSlope) {
    std::printf(
        "note: the slope correction's ramp filter is not part of this loop; it is analysed "
        "with the bias correction of Eqs. 30-31\n");
  }
  // A report, not a run: the verdict is in the output (and in "stable" with --json).
  return kExitOk;
}

}  // namespace flexctl::app
