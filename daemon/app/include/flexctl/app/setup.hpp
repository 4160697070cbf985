#pragma once

/// @file
/// Setup shared by every command: the plant model, step-response models and the control scheme
/// built from the effective configuration. Not real-time safe (allocates, throws).

#include <memory>
#include <string>

#include "flexctl/config/config.hpp"
#include "flexctl/config/model_file.hpp"
#include "flexctl/hal/beam_model.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "flexctl/mpc/step_model.hpp"

namespace flexctl::app {

/// Controller period Ts [s] of a configuration.
[[nodiscard]] double period_s(const config::Config& cfg) noexcept;

/// Step-model length Nm [samples]: controller.model_length_s / Ts, rounded.
[[nodiscard]] int model_length_samples(const config::Config& cfg) noexcept;

/// V_theta setpoint [V] of the configured joint-angle setpoint.
[[nodiscard]] double theta_setpoint_v(const config::Config& cfg) noexcept;

/// Step-response models from the exact ZOH plant: what stands in for the open-loop tests until a
/// model is identified. theta <- v_m integrates (constant-slope tail); the others hold.
[[nodiscard]] mpc::PlantStepModels exact_step_models(const hal::BeamModel& model, double ts_s,
                                                     int length);

/// What the constrained solve needs of the rig: each actuator's reach (`amplifiers.*.limit_v`
/// intersected with the DAQ output range times `amplifiers.*.gain_v_per_v`, the range only
/// when the DAQ is not ideal) and the potentiometer gain.
[[nodiscard]] mpc::RigLimits rig_limits(const config::Config& cfg) noexcept;

/// The step models a controller of `cfg` uses: the exact ZOH models of `plant` when
/// `model_path` is empty, else the identified models of that model file (`flexctl identify`),
/// checked against the configuration and used whole or not at all:
/// - the file must read and validate (schema, every pair, `end: true`, checksum);
/// - its ts_s must be loop.period_ms (coefficients are per sample);
/// - it must hold at least controller.model_length_s / Ts coefficients per pair. A longer model
///   is truncated to that length: the DMC only ever uses a_1..a_Nm and continues with its tail
///   rule, exactly what it does with the exact models. A shorter one is refused: the missing
///   coefficients would have to be invented;
/// - the pairs must have the plant's structure: theta <- v_m integrating (the joint angle
///   integrates the motor voltage), the other three self-regulating; anything else would make
///   the DMC extrapolate the wrong tail;
/// - its provenance must match the configuration (check_provenance, `force` as there).
/// @throws std::invalid_argument (exit code 2) whose message names the file and what is wrong.
/// @note Not real-time safe.
[[nodiscard]] mpc::PlantStepModels step_models_for(const config::Config& cfg,
                                                   const hal::BeamModel& plant,
                                                   const std::string& model_path, bool force);

/// The one comparison of a model file's provenance with the configuration it is used with
/// (config::compare_provenance): a key that changes the models' meaning (sensor, gains, ranges)
/// is refused, naming every such key with both values, unless `force`, which logs the same list
/// as a warning; keys that do not (rig name, channels, limits, plan) only warn.
/// @throws std::invalid_argument (exit code 2). @note Not real-time safe.
void check_provenance(const config::ModelFile& file, const config::Config& cfg, bool force);

/// What the observer correction needs besides the tuning: the potentiometer ADC step (0 with an
/// ideal DAQ) and the realisation threshold of the models (kIdentifiedRelativeThreshold for
/// identified ones), sharing `realizations` when not null.
[[nodiscard]] mpc::ObserverSetup observer_setup(
    const config::Config& cfg, const mpc::PlantStepModels& models,
    mpc::RealizationCache* realizations = nullptr) noexcept;

/// The configured scheme (kind overrides controller.scheme) on the given step models, with the
/// rig's limits when controller.constraints.enabled. A non-null `realizations` shares the
/// observer's realisations with the other schemes built through it (same result, one ERA).
/// @throws std::invalid_argument naming the setting at fault.
[[nodiscard]] std::unique_ptr<mpc::Scheme> build_scheme(
    const config::Config& cfg, mpc::SchemeKind kind, const mpc::PlantStepModels& models,
    mpc::RealizationCache* realizations = nullptr);

}  // namespace flexctl::app
