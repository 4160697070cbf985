#include "flexctl/runtime/supervisor.hpp"

#include <cmath>
#include <cstdio>
#include <numbers>
#include <stdexcept>
#include <string>

#include "flexctl/mpc/text.hpp"
#include "flexctl/mpc/units.hpp"

namespace flexctl::runtime {

using text::num;

std::string_view to_string(SupervisorState s) noexcept {
  switch (s) {
    case SupervisorState::kSafe:
      return "safe";
    case SupervisorState::kArmed:
      return "armed";
    case SupervisorState::kFault:
      return "fault";
  }
  return "unknown";
}

namespace {

void demand(bool ok, const std::string& message) {
  if (!ok) throw std::invalid_argument(message);
}

// Half a code is where quantised Gaussian noise stops being able to hold one code for
// `stuck_samples` readings in a row: at sigma = 0.5 code the likeliest code has probability
// 0.68 (true value at a code centre), so 200 identical readings have odds of about 1e-33.
// Without codes (the ideal DAQ) any noise moves the reading.
bool noisy_channel(double noise_v, const hal::DaqParams& daq, const hal::AnalogChannel& ch) {
  return noise_v > 0.0 && noise_v >= 0.5 * hal::code_step_v(daq, ch);
}

}  // namespace

SensorContext sensor_context(const config::Config& cfg) {
  SensorContext s;
  s.theta_gain_v_per_rad = cfg.plant.potentiometer.gain_v_per_rad;
  if (cfg.daq.backend != "sim") {
    // Real sensors on a 16-bit card always toggle the last code; a frozen one is a fault.
    s.theta_noisy = true;
    s.vibration_noisy = true;
    return s;
  }
  s.theta_noisy = noisy_channel(cfg.sim.noise.theta_v, cfg.daq, cfg.daq.theta_in);
  s.vibration_noisy = noisy_channel(cfg.sim.noise.strain_v, cfg.daq, cfg.daq.strain_in);
  return s;
}

Supervisor::Supervisor(const config::SupervisorParams& params, int overrun_burst,
                       const SensorContext& sensors)
    : params_(params), overrun_burst_(overrun_burst), sensors_(sensors) {
  demand(std::isfinite(params.theta_limit_deg) && params.theta_limit_deg > 0.0,
         "supervisor.theta_limit_deg (" + num(params.theta_limit_deg) + ") must be > 0");
  demand(std::isfinite(params.vibration_limit_v) && params.vibration_limit_v > 0.0,
         "supervisor.vibration_limit_v (" + num(params.vibration_limit_v) + ") must be > 0");
  demand(params.stuck_samples >= 2,
         "supervisor.stuck_samples (" + std::to_string(params.stuck_samples) + ") must be >= 2");
  demand(params.qp_iteration_limit_burst >= 1, "supervisor.qp_iteration_limit_burst (" +
                                                   std::to_string(params.qp_iteration_limit_burst) +
                                                   ") must be >= 1");
  demand(overrun_burst >= 1,
         "loop.overrun_burst (" + std::to_string(overrun_burst) + ") must be >= 1");
  demand(std::isfinite(sensors.theta_gain_v_per_rad) && sensors.theta_gain_v_per_rad > 0.0,
         "plant.potentiometer.gain_v_per_rad (" + num(sensors.theta_gain_v_per_rad) +
             ") must be > 0 for the angle limit");
  demand(std::isfinite(sensors.stuck_drive_v) && sensors.stuck_drive_v >= 0.0,
         "stuck_drive_v (" + num(sensors.stuck_drive_v) + ") must be >= 0");
  theta_limit_v_ = params.theta_limit_deg / mpc::kRadToDeg * sensors.theta_gain_v_per_rad;
}

bool Supervisor::arm() noexcept {
  if (state_ == SupervisorState::kFault) return false;
  state_ = SupervisorState::kArmed;
  return true;
}

void Supervisor::disarm() noexcept {
  if (state_ == SupervisorState::kArmed) state_ = SupervisorState::kSafe;
}

Fault Supervisor::latch(const FaultInfo& info) noexcept {
  if (state_ == SupervisorState::kFault) return Fault::kNone;
  state_ = SupervisorState::kFault;
  info_ = info;
  return info.fault;
}

void Supervisor::trip(const FaultInfo& info) noexcept { latch(info); }

Fault Supervisor::check_inputs(hal::IoStatus read_status, const hal::DaqInputs& in,
                               bool overrun) noexcept {
  overrun_run_ = overrun ? overrun_run_ + 1 : 0;
  switch (read_status) {
    case hal::IoStatus::kOk:
      break;
    case hal::IoStatus::kSaturated: {
      const bool theta = in.theta_saturated || !in.vib_saturated;
      return latch({.fault = Fault::kSensorRail,
                    .channel = theta ? InputChannel::kTheta : InputChannel::kVibration,
                    .value = theta ? in.v_theta_v : in.v_vib_v,
                    .io = read_status});
    }
    case hal::IoStatus::kNonFinite:
      break;  // the finiteness test below names the channel
    case hal::IoStatus::kTimeout:
      return latch({.fault = Fault::kDaqTimeout, .io = read_status});
    case hal::IoStatus::kReadError:
    case hal::IoStatus::kWriteError:
      return latch({.fault = Fault::kDaqReadError, .io = read_status});
  }
  if (!std::isfinite(in.v_theta_v) || !std::isfinite(in.v_vib_v)) {
    const bool theta = !std::isfinite(in.v_theta_v);
    return latch({.fault = Fault::kNonFiniteInput,
                  .channel = theta ? InputChannel::kTheta : InputChannel::kVibration,
                  .value = theta ? in.v_theta_v : in.v_vib_v,
                  .io = read_status});
  }
  if (std::abs(in.v_theta_v) > theta_limit_v_) {
    return latch({.fault = Fault::kAngleLimit,
                  .channel = InputChannel::kTheta,
                  .value = mpc::theta_deg_of(in.v_theta_v, sensors_.theta_gain_v_per_rad),
                  .limit = params_.theta_limit_deg});
  }
  if (std::abs(in.v_vib_v) > params_.vibration_limit_v) {
    return latch({.fault = Fault::kVibrationLimit,
                  .channel = InputChannel::kVibration,
                  .value = in.v_vib_v,
                  .limit = params_.vibration_limit_v});
  }
  if (const Fault f = check_stuck(in); f != Fault::kNone) return f;
  if (overrun_run_ >= static_cast<std::uint64_t>(overrun_burst_)) {
    return latch({.fault = Fault::kOverrunBurst,
                  .limit = static_cast<double>(overrun_burst_),
                  .count = overrun_run_});
  }
  return Fault::kNone;
}

Fault Supervisor::check_stuck(const hal::DaqInputs& in) noexcept {
  const std::array<double, 2> v{in.v_theta_v, in.v_vib_v};
  // A noise-free theta is only informative while the motor drives the joint (see SensorContext).
  const bool theta_driven = state_ == SupervisorState::kArmed &&
                            std::abs(last_applied_motor_v_) >= sensors_.stuck_drive_v;
  const std::array<bool, 2> watched{sensors_.theta_noisy || theta_driven, sensors_.vibration_noisy};
  for (std::size_t c = 0; c < 2; ++c) {
    if (!watched[c]) {
      same_run_[c] = 0;
    } else if (have_last_ && v[c] == last_[c]) {
      ++same_run_[c];
    } else {
      same_run_[c] = 1;
    }
  }
  last_ = v;
  have_last_ = true;
  const auto limit = static_cast<std::uint64_t>(params_.stuck_samples);
  for (std::size_t c = 0; c < 2; ++c) {
    if (same_run_[c] >= limit) {
      return latch({.fault = Fault::kSensorStuck,
                    .channel = c == 0 ? InputChannel::kTheta : InputChannel::kVibration,
                    .value = v[c],
                    .limit = static_cast<double>(params_.stuck_samples),
                    .count = same_run_[c]});
    }
  }
  return Fault::kNone;
}

Fault Supervisor::check_control(const LawOutcome& outcome, const mpc::Vec2& u) noexcept {
  if (outcome.fault.fault != Fault::kNone) return latch(outcome.fault);
  if (!std::isfinite(u[0]) || !std::isfinite(u[1])) {
    return latch({.fault = Fault::kNonFiniteOutput, .value = std::isfinite(u[0]) ? u[1] : u[0]});
  }
  qp_limit_run_ = outcome.solver_limit ? qp_limit_run_ + 1 : 0;
  if (qp_limit_run_ >= static_cast<std::uint64_t>(params_.qp_iteration_limit_burst)) {
    return latch({.fault = Fault::kQpIterationBurst,
                  .limit = static_cast<double>(params_.qp_iteration_limit_burst),
                  .count = qp_limit_run_});
  }
  return Fault::kNone;
}

Fault Supervisor::check_write(hal::IoStatus write_status, const mpc::Vec2& u_applied) noexcept {
  last_applied_motor_v_ = u_applied[0];
  switch (write_status) {
    case hal::IoStatus::kOk:
    case hal::IoStatus::kSaturated:  // clamped to the amplifier limit: normal operation
      return Fault::kNone;
    case hal::IoStatus::kTimeout:
      return latch({.fault = Fault::kDaqTimeout, .io = write_status});
    case hal::IoStatus::kNonFinite:
    case hal::IoStatus::kReadError:
    case hal::IoStatus::kWriteError:
      return latch({.fault = Fault::kDaqWriteError, .io = write_status});
  }
  return Fault::kNone;
}

}  // namespace flexctl::runtime
