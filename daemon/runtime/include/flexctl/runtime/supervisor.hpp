#pragma once

/// @file
/// The safety supervisor of the control loop: states SAFE -> ARMED -> FAULT (latched) and the
/// per-sample checks that trip a fault. Clock-free and real-time safe; the loop calls it three
/// times per sample (after the read, after the controller, after the write).

#include <array>
#include <cstdint>
#include <limits>
#include <string_view>

#include "flexctl/config/config.hpp"
#include "flexctl/hal/daq.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "flexctl/runtime/fault.hpp"
#include "flexctl/runtime/law.hpp"

namespace flexctl::runtime {

/// Supervisor state. SAFE: outputs 0 V, controller idle. ARMED: controller drives the outputs.
/// FAULT: outputs 0 V, latched until the supervisor is destroyed (a new run builds a new one).
enum class SupervisorState : std::uint8_t { kSafe, kArmed, kFault };

/// "safe", "armed", "fault". @note Real-time safe.
[[nodiscard]] std::string_view to_string(SupervisorState s) noexcept;

/// What the supervisor needs to know about the sensors beyond `supervisor.*`.
///
/// Stuck-sensor rule: a channel flagged noisy (its noise is at least half an ADC code, or it is
/// real hardware) is stuck when it reads the bit-identical value `stuck_samples` times in a row,
/// in any state: a live 16-bit channel with that much noise never holds one code for long. A
/// noise-free channel (the ideal or noise-free sim) is legitimately constant at rest, so only
/// theta is watched, and only while ARMED with |applied v_m| >= `stuck_drive_v` in the previous
/// sample: a driven integrating joint must move, and a joint that does not (frozen sensor or
/// stalled hub) is a fault either way. A noise-free vibration channel is never declared stuck.
struct SensorContext {
  double theta_gain_v_per_rad = 0.3979;  ///< k_theta, converts the angle limit to V_theta [V/rad]
  bool theta_noisy = false;              ///< theta input noise >= 0.5 code (or real hardware)
  bool vibration_noisy = false;          ///< vibration input noise >= 0.5 code (or real hardware)
  double stuck_drive_v = 0.5;            ///< |v_m| at the actuator that must move theta [V]
};

/// The sensor context of a configuration: k_theta from `plant.potentiometer.gain_v_per_rad`;
/// channels are noisy on the comedi backend, and on the sim when `sim.noise.*` is at least half
/// an ADC code of that channel (any positive noise with `daq.ideal`). @note Not real-time safe.
[[nodiscard]] SensorContext sensor_context(const config::Config& cfg);

/// The safety supervisor. Lifecycle: built in SAFE; `arm()` moves to ARMED when nothing is
/// latched, `disarm()` back to SAFE; the first failed check latches FAULT for good. Checks run in
/// every state: a broken sensor or a late loop trips a fault even while SAFE, so it is known before
/// arming.
class Supervisor {
 public:
  /// @throws std::invalid_argument naming the setting (`supervisor.stuck_samples` (1) must be
  /// >= 2, ...) on limits that are not positive or counts below their minimum.
  Supervisor(const config::SupervisorParams& params, int overrun_burst,
             const SensorContext& sensors);

  [[nodiscard]] SupervisorState state() const noexcept { return state_; }
  [[nodiscard]] Fault fault() const noexcept { return info_.fault; }
  [[nodiscard]] const FaultInfo& fault_info() const noexcept { return info_; }

  /// SAFE -> ARMED. Refused (returns false) when a fault is latched; true when already ARMED.
  /// @note Real-time safe.
  bool arm() noexcept;

  /// ARMED -> SAFE, the end of a run that no fault ended; no effect in SAFE or FAULT (a latched
  /// fault stays latched). @note Real-time safe.
  void disarm() noexcept;

  /// Checks one sample's inputs and timing: DAQ read status, rails, finiteness, angle and
  /// vibration limits, stuck inputs, overrun bursts. Returns the fault this call latched, or
  /// kNone. @note Real-time safe.
  Fault check_inputs(hal::IoStatus read_status, const hal::DaqInputs& in, bool overrun) noexcept;

  /// Checks the law's outcome of an ARMED sample: a fault the law reports (latched as it
  /// is), a non-finite output, a burst of solver iteration limits. @note Real-time safe.
  Fault check_control(const LawOutcome& outcome, const mpc::Vec2& u) noexcept;

  /// Checks the DAQ write and remembers the applied outputs (they gate the noise-free stuck
  /// rule of the next sample). @note Real-time safe.
  Fault check_write(hal::IoStatus write_status, const mpc::Vec2& u_applied) noexcept;

  /// Latches a fault found outside the checks (the loop wrapper's exception path). Ignored when
  /// a fault is already latched. @note Real-time safe.
  void trip(const FaultInfo& info) noexcept;

 private:
  Fault latch(const FaultInfo& info) noexcept;
  Fault check_stuck(const hal::DaqInputs& in) noexcept;

  config::SupervisorParams params_;
  int overrun_burst_;
  SensorContext sensors_;
  double theta_limit_v_;

  SupervisorState state_ = SupervisorState::kSafe;
  FaultInfo info_;
  bool have_last_ = false;
  std::array<double, 2> last_{};             // previous readings [V]
  std::array<std::uint64_t, 2> same_run_{};  // identical readings in a row, per channel
  std::uint64_t overrun_run_ = 0;
  std::uint64_t qp_limit_run_ = 0;
  double last_applied_motor_v_ = 0.0;
};

}  // namespace flexctl::runtime
