#include "flexctl/app/analyze.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <string>
#include <vector>

#include "flexctl/app/setup.hpp"
#include "flexctl/mpc/realization.hpp"

namespace flexctl::app {

const char* to_string(StabilityVerdict v) noexcept {
  switch (v) {
    case StabilityVerdict::kStable:
      return "stable";
    case StabilityVerdict::kUnstable:
      return "unstable";
    case StabilityVerdict::kUnknown:
      return "unknown";
  }
  return "unknown";
}

namespace {

/// Smallest coefficient error the verdict allows a realisation, relative to the largest
/// transient (step response less its ramp) of the same CV [-]. The stored sigma
/// is the white-noise part of the estimation error only; the ridge and the FIR truncation add a
/// bias of their own, about 1e-3 of the peak (what the observer's realisation of identified models
/// already allows, mpc::kIdentifiedRelativeThreshold). On the noise-free paper-simulation the sigma
/// is 1e-5 of the peak and the identified vibration <- v_m pair is 2e-4 away from every realisation
/// of up to 40 states: without this floor every tuning there would be "unknown".
constexpr double kModelErrorFloorRelative = mpc::kIdentifiedRelativeThreshold;

/// The realisation of controller `c`'s own models within their noise.
mpc::NoiseRealization realize_controller(const mpc::PlantStepModels& models,
                                         const mpc::SchemeController& c) {
  // The transient of a pair: its step response less its ramp (an integrating pair's slope
  // times k), which is what the realisation has to reproduce beyond the exact integrator.
  const auto transient_peak = [&](int cv, int mv) {
    const mpc::StepModel& sm =
        models.pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)];
    const Eigen::VectorXd ramp =
        sm.slope() * Eigen::VectorXd::LinSpaced(sm.length(), 1.0, static_cast<double>(sm.length()));
    return (sm.coefficients() - ramp).cwiseAbs().maxCoeff();
  };
  std::vector<std::vector<mpc::StepModel>> m;
  std::vector<std::vector<Eigen::VectorXd>> sigma;
  for (const int cv : c.cvs) {
    // Both MVs are DAQ volts, so a CV's responses compare: an error on it below the floor of its
    // largest one is beyond what the identification resolves, whichever pair it is in.
    double row_peak = 0.0;
    for (const int mv : c.mvs) row_peak = std::max(row_peak, transient_peak(cv, mv));
    m.emplace_back();
    sigma.emplace_back();
    for (const int mv : c.mvs) {
      const auto i = static_cast<std::size_t>(cv);
      const auto j = static_cast<std::size_t>(mv);
      m.back().push_back(models.pair[i][j]);
      sigma.back().push_back(
          models.coefficient_sigma[i][j].cwiseMax(kModelErrorFloorRelative * row_peak));
    }
  }
  return mpc::realize_within_noise(m, sigma, models.ts_s);
}

/// "theta, vibration <- v_m" for the messages.
std::string controller_name(const mpc::SchemeController& c) {
  static constexpr const char* kCv[] = {"theta", "vibration"};
  static constexpr const char* kMv[] = {"v_m", "v_p"};
  std::string s;
  for (const int cv : c.cvs) s += (s.empty() ? "" : ", ") + std::string(kCv[cv]);
  s += " <-";
  for (std::size_t k = 0; k < c.mvs.size(); ++k) s += (k ? ", " : " ") + std::string(kMv[c.mvs[k]]);
  return s;
}

}  // namespace

TuningAnalysis analyze_tuning(const config::Config& cfg, const hal::BeamModel& plant,
                              mpc::SchemeKind kind, const mpc::PlantStepModels& models) {
  mpc::ControllerParams params = cfg.controller;
  params.scheme = kind;
  const double ts = period_s(cfg);
  const hal::ZohPlant z = hal::discretise_zoh(plant.A(), plant.B(), ts);
  const mpc::DiscretePlant dp{z.Ad, z.Bd, plant.C(), plant.tip_row()};
  const mpc::ObserverSetup observer = observer_setup(cfg, models);
  TuningAnalysis out;
  if (models.identified) {
    std::vector<mpc::Realization> rs;
    for (const mpc::SchemeController& c : mpc::scheme_controllers(kind)) {
      bool has_sigma = true;
      for (const int cv : c.cvs) {
        for (const int mv : c.mvs) {
          has_sigma =
              has_sigma &&
              models.coefficient_sigma[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)]
                      .size() > 0;
        }
      }
      if (!has_sigma) {
        out.why = "the models of " + controller_name(c) + " carry no coefficient noise";
        break;
      }
      mpc::NoiseRealization nr = realize_controller(models, c);
      if (!nr.fits) {
        out.why = "the models of " + controller_name(c) + ": " + nr.why;
        break;
      }
      rs.push_back(std::move(nr.realization));
    }
    if (out.why.empty()) {
      out.result = mpc::analyze(params, models, ts, dp, std::move(rs), observer);
      out.verdict = out.result.stable ? StabilityVerdict::kStable : StabilityVerdict::kUnstable;
    } else {
      out.result = mpc::analyze(params, models, ts, dp, observer.realization, observer);
      out.verdict = StabilityVerdict::kUnknown;
    }
    return out;
  }
  out.result = mpc::analyze(params, models, ts, dp, observer.realization, observer);
  out.verdict = out.result.stable ? StabilityVerdict::kStable : StabilityVerdict::kUnstable;
  return out;
}

void check_stability(const config::Config& cfg, const hal::BeamModel& plant, mpc::SchemeKind kind,
                     const mpc::PlantStepModels& models, bool force) {
  const TuningAnalysis a = analyze_tuning(cfg, plant, kind, models);
  const std::string scheme(mpc::to_string(kind));
  if (a.verdict == StabilityVerdict::kStable) {
    spdlog::debug("{}: predicted closed-loop spectral radius {:.6f}", scheme,
                  a.result.spectral_radius);
    return;
  }
  std::string what;
  if (a.verdict == StabilityVerdict::kUnstable) {
    what = scheme + " with this tuning is predicted unstable: closed-loop spectral radius " +
           fmt::format("{:.6g}", a.result.spectral_radius) + " >= 1 (flexctl analyze --scheme " +
           scheme +
           " shows the poles; look at controller.move_suppression, output_weight and the "
           "horizons)";
  } else {
    what = scheme + " with these identified models has no trustworthy stability verdict: " + a.why +
           " (identify again with more repeats or a longer hold, or check flexctl " +
           "simulate --model)";
  }
  if (!force) throw UnstableTuningError(what + "; --force arms it anyway");
  spdlog::warn("{}; armed because of --force", what);
}

}  // namespace flexctl::app
