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

/// What the closed-loop analysis of a tuning can say.
enum class StabilityVerdict {
  kStable,    ///< predicted stable (exact models, or a realisation within the noise)
  kUnstable,  ///< predicted unstable, as trustworthy as kStable
  kUnknown,   ///< identified models that no stable realisation fits within their noise
};

/// "stable", "unstable" or "unknown" (the `verdict` of analyze --json).
[[nodiscard]] const char* to_string(StabilityVerdict v) noexcept;

/// A tuning's analysis and the verdict on it.
struct TuningAnalysis {
  /// The loop analysed: on exact models their ERA; on identified ones the realisation of
  /// mpc::realize_within_noise when every controller's models have one, else the ERA above
  /// kIdentifiedRelativeThreshold (shown, but not what the verdict rests on).
  mpc::AnalysisResult result;
  StabilityVerdict verdict = StabilityVerdict::kUnknown;
  /// Why the verdict is kUnknown (which controller's models fit no realisation, and by how
  /// much); empty otherwise.
  std::string why;
};

/// The unconstrained DMC loop of `kind` with the configured correction (the bias of Eqs. 30-31,
/// or the observers `build_scheme` gives the scheme; see mpc/analysis.hpp) and the controllers
/// built from `models` on the ZOH of `plant` at the loop period, and its verdict. Identified
/// models (`models.identified`) are realised per controller by mpc::realize_within_noise with
/// their coefficient noise: the order is chosen against the noise and the realisation must
/// reproduce the step models within it, so that the loop analysed is the FIR controller's to
/// within what the identification knows; where none does, the verdict is kUnknown. Not
/// real-time safe. @throws std::invalid_argument on a model set that does not fit the
/// configuration.
[[nodiscard]] TuningAnalysis analyze_tuning(const config::Config& cfg, const hal::BeamModel& plant,
                                            mpc::SchemeKind kind,
                                            const mpc::PlantStepModels& models);

/// Thrown when a tuning's predicted closed loop is unstable or unknown and arming was not forced.
class UnstableTuningError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// Refuses to arm a tuning whose verdict (analyze_tuning) is not kStable: throws
/// UnstableTuningError with the spectral radius and the settings to look at when the loop is
/// predicted unstable, or with why the identified models allow no verdict; logs the same as a
/// warning instead when `force`. Not real-time safe.
void check_stability(const config::Config& cfg, const hal::BeamModel& plant, mpc::SchemeKind kind,
                     const mpc::PlantStepModels& models, bool force);

}  // namespace flexctl::app
