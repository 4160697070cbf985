#pragma once

/// @file
/// Closed-loop pole check of a tuning on the configured plant before it is armed
/// (`flexctl analyze`, and the refusal of `run` and `serve` to arm an unstable loop).

#include <string>

#include "flexctl/config/config.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/mpc/analysis.hpp"
#include "flexctl/mpc/step_model.hpp"

namespace flexctl::app {

/// The unconstrained DMC loop of `kind` with the configured correction (the bias of Eqs. 30-31,
/// or the observers `build_scheme` gives the scheme; see mpc/analysis.hpp) and the controllers
/// built from `models` on the ZOH of `plant` at the loop period. Identified models
/// (`models.identified`) are realised above their noise floor. Not real-time safe.
/// @throws std::invalid_argument on a model set that does not fit the configuration.
[[nodiscard]] mpc::AnalysisResult analyze_tuning(const config::Config& cfg,
                                                 const hal::BeamModel& plant, mpc::SchemeKind kind,
                                                 const mpc::PlantStepModels& models);

/// Thrown when a tuning's predicted closed loop is unstable and arming was not forced.
class UnstableTuningError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// Refuses to arm an unstable tuning: runs analyze_tuning and throws UnstableTuningError with
/// the spectral radius and the settings to look at when the loop is predicted unstable; logs
/// a warning instead when `force`, and always with identified models, whose realisation is only
/// an approximation of the FIR controller (see analyze.cpp). Not real-time safe.
void check_stability(const config::Config& cfg, const hal::BeamModel& plant, mpc::SchemeKind kind,
                     const mpc::PlantStepModels& models, bool force);

}  // namespace flexctl::app
