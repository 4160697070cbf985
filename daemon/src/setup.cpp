#include "flexctl/daemon/setup.hpp"

#include <cmath>
#include <numbers>

namespace flexctl::daemon {

double period_s(const config::Config& cfg) noexcept { return cfg.loop.period_ms * 1e-3; }

int model_length_samples(const config::Config& cfg) noexcept {
  return static_cast<int>(std::lround(cfg.controller.model_length_s / period_s(cfg)));
}

double theta_setpoint_v(const config::Config& cfg) noexcept {
  return cfg.plant.potentiometer.gain_v_per_rad * cfg.motion.setpoint_deg * std::numbers::pi /
         180.0;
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

std::unique_ptr<mpc::Scheme> build_scheme(const config::Config& cfg, mpc::SchemeKind kind,
                                          const mpc::PlantStepModels& models) {
  mpc::ControllerParams params = cfg.controller;
  params.scheme = kind;
  return mpc::make_scheme(params, models, period_s(cfg), theta_setpoint_v(cfg));
}

}  // namespace flexctl::daemon
