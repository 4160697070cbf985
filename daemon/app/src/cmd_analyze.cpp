#include <algorithm>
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
  // "freq_hz" (the natural frequency) and "damping_pct" first, as scripts have read them.
  j.begin_object()
      .key("freq_hz")
      .value(m->natural_freq_hz)
      .key("damping_pct")
      .value(m->damping_pct);
  j.key("damped_freq_hz").value(m->damped_freq_hz).key("natural_freq_hz").value(m->natural_freq_hz);
  j.key("tip_energy_share").value(m->tip_energy_share);
  j.key("re").value(m->pole.real()).key("im").value(m->pole.imag()).end_object();
}

void print_mode(const char* what, const std::optional<mpc::VibrationMode>& m, bool share) {
  if (!m) {
    std::printf("%-28s none above %.1f Hz\n", what, mpc::kVibrationMinFreqHz);
    return;
  }
  std::printf("%-28s damped %.4f Hz, natural %.4f Hz, damping %.3f %%, |p| %.6f", what,
              m->damped_freq_hz, m->natural_freq_hz, m->damping_pct, std::abs(m->pole));
  if (share) {
    std::printf(", %.0f %% of the tip's oscillation energy", 100.0 * m->tip_energy_share);
  }
  std::printf("\n");
}

void print_pole(std::complex<double> p) {
  std::printf("  %+.6f %+.6fi  |p| %.6f", p.real(), p.imag(), std::abs(p));
}

}  // namespace

int cmd_analyze(const config::Config& cfg, const AnalyzeOptions& opt) {
  const mpc::SchemeKind kind = mpc::parse_scheme(opt.scheme);
  const hal::BeamModel plant(cfg.plant);
  const bool identified = !opt.model_path.empty();
  const mpc::PlantStepModels models = step_models_for(cfg, plant, opt.model_path, opt.force);
  const TuningAnalysis a = analyze_tuning(cfg, plant, kind, models);
  const mpc::AnalysisResult& r = a.result;
  const std::string configured(mpc::to_string(cfg.controller.correction));
  // The slope correction's ramp filter is not in the loop; it is analysed with the bias.
  const char* modelled = r.observers > 0 ? "observer" : "bias";

  if (opt.json) {
    JsonWriter j;
    j.begin_object().key("scheme").value(mpc::to_string(kind));
    j.key("model").value(identified ? opt.model_path : std::string("exact"));
    j.key("stable").value(a.verdict == StabilityVerdict::kStable);
    j.key("verdict").value(to_string(a.verdict));
    if (!a.why.empty()) j.key("verdict_why").value(a.why);
    j.key("spectral_radius").value(r.spectral_radius);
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
    j.key("marginal_poles").begin_array();
    for (const mpc::MarginalPole& m : r.marginal_poles) {
      j.begin_object().key("re").value(m.pole.real()).key("im").value(m.pole.imag());
      j.key("cause").value(m.cause).end_object();
    }
    j.end_array();
    poles("counted_poles", r.counted_poles);
    poles("nominal_poles", r.nominal_poles);
    // The "vibration" of the JSON contract: the pole pair that dominates the tip response.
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
  const std::size_t marginal = r.marginal_poles.size();
  static constexpr const char* kVerdictText[] = {"stable", "UNSTABLE", "UNKNOWN"};
  std::printf("%-28s %s: spectral radius %.6f over %zu of %zu poles", "closed loop",
              kVerdictText[static_cast<int>(a.verdict)], r.spectral_radius, r.counted_poles.size(),
              r.poles.size());
  if (marginal > 0) std::printf(", %zu marginal listed apart", marginal);
  std::printf("\n");
  std::printf("%-28s %s", "correction in the loop", modelled);
  if (r.observers > 0) {
    std::printf(" (%d controller(s), estimator spectral radius %.6f)", r.observers,
                r.estimator_spectral_radius);
  }
  std::printf("\n");
  print_mode("dominant vibration (tip)", r.dominant_vibration, true);
  print_mode("least damped vibration", r.vibration, false);
  if (r.exact_models) {
    // The rest of the spectrum is the plant's own: the mismatch e = x - M xh follows it.
    std::printf(
        "%-28s %zu of the %zu poles, radius %.6f; the other %zu are the plant's "
        "open-loop poles, which a model mismatch follows\n",
        "nominal loop (exact models)", r.nominal_poles.size(), r.poles.size(),
        r.nominal_poles.empty() ? 0.0 : std::abs(r.nominal_poles.front()),
        r.poles.size() - r.nominal_poles.size());
  }
  if (marginal > 0) {
    std::printf("marginal poles (|p| = 1, not in the radius):\n");
    for (const mpc::MarginalPole& m : r.marginal_poles) {
      print_pole(m.pole);
      std::printf("  %s\n", m.cause.c_str());
    }
  }
  constexpr std::size_t kShown = 12;
  const std::size_t shown = std::min(kShown, r.counted_poles.size());
  std::printf("poles in the radius, largest |p| first (%zu of %zu%s):\n", shown,
              r.counted_poles.size(), shown < r.counted_poles.size() ? "; --json lists all" : "");
  for (std::size_t i = 0; i < shown; ++i) {
    print_pole(r.counted_poles[i]);
    std::printf("\n");
  }
  if (identified) {
    if (a.verdict == StabilityVerdict::kUnknown) {
      std::printf("no verdict: %s; the loop shown is the ERA's, not trustworthy\n", a.why.c_str());
    } else {
      std::printf(
          "note: identified models: the loop is that of a realisation that reproduces their step "
          "responses within the identification's noise\n");
    }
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
