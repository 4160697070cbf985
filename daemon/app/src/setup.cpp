#include "flexctl/app/setup.hpp"

#include <spdlog/fmt/fmt.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

#include "flexctl/config/model_file.hpp"
#include "flexctl/mpc/units.hpp"

namespace flexctl::app {

double period_s(const config::Config& cfg) noexcept { return cfg.loop.period_ms * 1e-3; }

int model_length_samples(const config::Config& cfg) noexcept {
  return static_cast<int>(std::lround(cfg.controller.model_length_s / period_s(cfg)));
}

double theta_setpoint_v(const config::Config& cfg) noexcept {
  return mpc::v_theta_of(cfg.motion.setpoint_deg, cfg.plant.potentiometer.gain_v_per_rad);
}

mpc::PlantStepModels exact_step_models(const hal::BeamModel& model, double ts_s, int length) {
  mpc::PlantStepModels m;
  m.ts_s = ts_s;
  for (const hal::PlantInput input : {hal::kMotorInput, hal::kPztInput}) {
    const Eigen::MatrixXd s = hal::step_responses(model, input, ts_s, length);
    for (const hal::PlantOutput output : {hal::kThetaOutput, hal::kVibrationOutput}) {
      const bool integrating = input == hal::kMotorInput && output == hal::kThetaOutput;
      m.pair[static_cast<std::size_t>(output)][static_cast<std::size_t>(input)] =
          mpc::StepModel(s.col(output), integrating);
    }
  }
  return m;
}

namespace {

/// Reach of one actuator: the amplifier clamps to +-limit first, then the DAQ channel clamps the
/// command (actuator / gain) to its range.
mpc::ActuatorRange reach(const hal::AmplifierParams& amp, const hal::AnalogChannel& out,
                         bool ideal) noexcept {
  mpc::ActuatorRange r{.min_v = -amp.limit_v, .max_v = amp.limit_v};
  if (!ideal) {
    r.min_v = std::max(r.min_v, amp.gain_v_per_v * out.min_v);
    r.max_v = std::min(r.max_v, amp.gain_v_per_v * out.max_v);
  }
  return r;
}

}  // namespace

mpc::RigLimits rig_limits(const config::Config& cfg) noexcept {
  mpc::RigLimits r;
  r.actuators[0] = reach(cfg.amplifiers.motor, cfg.daq.motor_out, cfg.daq.ideal);
  r.actuators[1] = reach(cfg.amplifiers.pzt, cfg.daq.pzt_out, cfg.daq.ideal);
  r.theta_gain_v_per_rad = cfg.plant.potentiometer.gain_v_per_rad;
  return r;
}

void check_provenance(const config::ModelFile& file, const config::Config& cfg, bool force) {
  const std::vector<config::ProvenanceMismatch> diff =
      config::compare_provenance(file.metadata.provenance, cfg);
  std::string meaning;
  std::string informational;
  for (const config::ProvenanceMismatch& d : diff) {
    std::string& list = d.effect == config::ProvenanceEffect::kMeaning ? meaning : informational;
    list += fmt::format("{}{} (model {}, configuration {})", list.empty() ? "" : ", ", d.key,
                        d.recorded, d.configured);
  }
  const std::string where = "model file " + file.path;
  if (!informational.empty()) {
    spdlog::warn("{} was identified with other settings that do not change its meaning: {}", where,
                 informational);
  }
  if (meaning.empty()) return;
  const std::string what =
      where + " was identified with settings that change what its models " + "mean: " + meaning;
  if (!force) {
    throw std::invalid_argument(what +
                                "; identify the model again with this configuration, or --force "
                                "to use it anyway");
  }
  spdlog::warn("{}; used because of --force", what);
}

mpc::PlantStepModels step_models_for(const config::Config& cfg, const hal::BeamModel& plant,
                                     const std::string& model_path, bool force) {
  const double ts = period_s(cfg);
  const int length = model_length_samples(cfg);
  if (model_path.empty()) return exact_step_models(plant, ts, length);

  config::ModelFile file;
  try {
    file = config::read_model_file(model_path);
    config::check_compatible(file, ts);
  } catch (const config::ConfigError& e) {
    throw std::invalid_argument(e.what());  // the reader's message names the file and line
  }
  check_provenance(file, cfg, force);
  const std::string where = "model file " + model_path;
  mpc::PlantStepModels out;
  out.ts_s = file.models.ts_s;
  for (int cv = 0; cv < 2; ++cv) {
    for (int mv = 0; mv < 2; ++mv) {
      const mpc::StepModel& m =
          file.models.pair[static_cast<std::size_t>(cv)][static_cast<std::size_t>(mv)];
      const char* key = config::model_pair_key(cv, mv);
      if (m.length() < length) {
        throw std::invalid_argument(fmt::format(
            "{}: {} has {} coefficients, but controller.model_length_s = {:g} s needs {} at "
            "Ts = {:g} s; identify with a longer identification.hold_s or shorten the model length",
            where, key, m.length(), cfg.controller.model_length_s, length, ts));
      }
      const bool integrating = cv == 0 && mv == 0;
      if (m.integrating() != integrating) {
        throw std::invalid_argument(
            where + ": " + key + " is " + (m.integrating() ? "integrating" : "self-regulating") +
            ", but the controller models " + key + " as " +
            (integrating ? "integrating (the joint angle integrates the motor voltage)"
                         : "self-regulating") +
            "; the identification did not see the plant's structure: identify again");
      }
      const auto ucv = static_cast<std::size_t>(cv);
      const auto umv = static_cast<std::size_t>(mv);
      out.pair[ucv][umv] = mpc::StepModel(m.coefficients().head(length), integrating);
      const Eigen::VectorXd& sigma = file.models.coefficient_sigma[ucv][umv];
      if (sigma.size() > 0) out.coefficient_sigma[ucv][umv] = sigma.head(length);
    }
  }
  out.identified = true;
  const Eigen::Index file_length = file.models.pair[0][0].length();
  if (file_length > length) {
    spdlog::info("{}: using the first {} of {} coefficients per pair (controller.model_length_s)",
                 where, length, file_length);
  }
  return out;
}

mpc::ObserverSetup observer_setup(const config::Config& cfg, const mpc::PlantStepModels& models,
                                  mpc::RealizationCache* realizations) noexcept {
  mpc::ObserverSetup observer;
  observer.realizations = realizations;
  if (models.identified)
    observer.realization.relative_threshold = mpc::kIdentifiedRelativeThreshold;
  observer.adc_lsb_v = hal::code_step_v(cfg.daq, cfg.daq.theta_in);
  return observer;
}

std::unique_ptr<mpc::Scheme> build_scheme(const config::Config& cfg, mpc::SchemeKind kind,
                                          const mpc::PlantStepModels& models,
                                          mpc::RealizationCache* realizations) {
  mpc::ControllerParams params = cfg.controller;
  params.scheme = kind;
  std::unique_ptr<mpc::Scheme> scheme =
      mpc::make_scheme(params, models, period_s(cfg), theta_setpoint_v(cfg), rig_limits(cfg),
                       observer_setup(cfg, models, realizations));
  // Above ~1e10 the gain loses digits to the LDLT solve; say so before the loop runs on it.
  constexpr double kIllConditioned = 1e10;
  const double cond = scheme->hessian_condition();
  if (cond > kIllConditioned) {
    spdlog::warn(
        "{}: Hessian A^T Q A + R has condition number {:.3g}; raise "
        "controller.move_suppression",
        mpc::to_string(kind), cond);
  } else {
    spdlog::debug("{}: Hessian condition number {:.3g}", mpc::to_string(kind), cond);
  }
  return scheme;
}

}  // namespace flexctl::app
