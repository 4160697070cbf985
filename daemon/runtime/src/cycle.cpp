#include "flexctl/runtime/cycle.hpp"

#include <numbers>
#include <stdexcept>
#include <string>

#include "flexctl/hal/sim_daq.hpp"
#include "flexctl/mpc/units.hpp"
#include "flexctl/runtime/telemetry.hpp"

namespace flexctl::runtime {

namespace {
constexpr double kNsToUs = 1e-3;

bool written(hal::IoStatus s) noexcept {
  return s == hal::IoStatus::kOk || s == hal::IoStatus::kSaturated;
}

// Writes 0 V to every output. `applied` is 0 V once a write went through; when none did, it is
// what the backend says the outputs still hold (the sim: the last outputs, which a failed write
// leaves on the amplifiers; hardware: NaN, unknown). Recording 0 V regardless would claim a
// safe state that a failing card never reached.
hal::IoStatus zero_outputs(hal::Daq& daq, mpc::Vec2& applied) noexcept {
  hal::IoStatus s = daq.make_safe();
  if (written(s)) {
    applied = {0.0, 0.0};
    return s;
  }
  // Once more, through write(), which also reports what the outputs hold when it fails.
  hal::DaqOutputs held;
  s = daq.write(hal::DaqOutputs{}, held);
  applied = written(s) ? mpc::Vec2{0.0, 0.0} : mpc::Vec2{held.v_m_v, held.v_p_v};
  return s;
}
}  // namespace

ControlCycle::ControlCycle(hal::Daq& daq, CycleLaw& law, const config::SupervisorParams& supervisor,
                           int overrun_burst, const SensorContext& sensors,
                           const CycleOptions& options)
    : daq_(daq),
      law_(&law),
      supervisor_(supervisor, overrun_burst, sensors),
      history_(supervisor.history_cycles),
      options_(options),
      theta_gain_v_per_rad_(sensors.theta_gain_v_per_rad),
      setpoint_deg_(options.setpoint_deg) {}

bool ControlCycle::set_setpoint(double theta_sp_deg) noexcept {
  if (!law_->set_setpoint(mpc::v_theta_of(theta_sp_deg, theta_gain_v_per_rad_))) return false;
  setpoint_deg_ = theta_sp_deg;
  return true;
}

void ControlCycle::note_fault(SupervisorState before, std::uint64_t sample, double t_s) noexcept {
  state_before_ = before;
  fault_sample_ = sample;
  fault_t_s_ = t_s;
}

const CycleRecord& ControlCycle::step(const CycleInput& in) noexcept {
  CycleRecord& r = rec_;
  r = CycleRecord{};
  r.sample = in.sample;
  r.t_s = in.t_s;
  r.wake_late_us = in.wake_late_us;
  r.overrun = in.overrun;
  r.setpoint_deg = setpoint_deg_;
  const SupervisorState before = supervisor_.state();

  r.read_status = daq_.read(in_);
  r.y = {in_.v_theta_v, in_.v_vib_v};
  r.theta_meas_deg = mpc::theta_deg_of(r.y[0], theta_gain_v_per_rad_);
  if (options_.truth != nullptr) r.truth = options_.truth->sample();
  (void)supervisor_.check_inputs(r.read_status, in_, in.overrun);

  if (disarm_requested_) {
    arm_requested_ = false;
    supervisor_.disarm();
  } else if (arm_requested_) {
    arm_requested_ = false;
    // Still SAFE here means this sample's input checks all passed.
    if (supervisor_.state() == SupervisorState::kSafe && supervisor_.arm()) {
      law_->reset(r.y, mpc::Vec2{0.0, 0.0});  // SAFE held 0 V: bumpless from rest
    }
  }

  if (supervisor_.state() == SupervisorState::kArmed) {
    r.controlled = true;
    const LawOutcome outcome = law_->update(r.y, r.u_cmd);
    r.law_status = outcome.status;
    r.law_iterations = outcome.iterations;
    // A fault here makes the state FAULT below: the law's outputs are never written.
    (void)supervisor_.check_control(outcome, r.u_cmd);
  }

  if (supervisor_.state() == SupervisorState::kFault) {
    // Same sample as the failed check: nothing the controller computed reaches an amplifier.
    r.write_status = zero_outputs(daq_, r.u_applied);
  } else {
    const hal::DaqOutputs cmd{.v_m_v = r.u_cmd[0], .v_p_v = r.u_cmd[1]};
    hal::DaqOutputs applied;
    r.write_status = daq_.write(cmd, applied);
    r.u_applied = {applied.v_m_v, applied.v_p_v};
    if (supervisor_.check_write(r.write_status, r.u_applied) != Fault::kNone) {
      // write_status keeps the failed write's status: it is what the fault names.
      (void)zero_outputs(daq_, r.u_applied);
    } else if (supervisor_.state() == SupervisorState::kArmed) {
      // The profile learns the move really applied, never the unclipped one.
      law_->commit(r.u_applied);
    }
  }

  if (before != SupervisorState::kFault && supervisor_.state() == SupervisorState::kFault) {
    note_fault(before, in.sample, in.t_s);
  }
  if (options_.clock != nullptr) {
    r.compute_us = static_cast<double>(options_.clock() - in.wake_ns) * kNsToUs;
  }
  publish(r);
  return r;
}

void ControlCycle::publish(CycleRecord& r) noexcept {
  r.state = supervisor_.state();
  r.fault = supervisor_.fault();
  history_.push(r);
  if (options_.sink != nullptr) options_.sink->push(r);
}

hal::IoStatus ControlCycle::make_safe() noexcept { return daq_.make_safe(); }

void ControlCycle::trip(const FaultInfo& info, std::uint64_t sample, double t_s) noexcept {
  const SupervisorState before = supervisor_.state();
  supervisor_.trip(info);
  if (before != SupervisorState::kFault) note_fault(before, sample, t_s);
  // The trip is recorded as a sample of its own, like every other fault's zeroing: the history,
  // the fault report and the telemetry end on what the outputs hold after it, not on the last
  // driven sample. Nothing was read or computed in it.
  CycleRecord& r = rec_;
  r = CycleRecord{};
  r.sample = sample;
  r.t_s = t_s;
  r.setpoint_deg = setpoint_deg_;
  r.y = {CycleRecord::kNaN, CycleRecord::kNaN};
  r.write_status = zero_outputs(daq_, r.u_applied);
  publish(r);
}

}  // namespace flexctl::runtime
