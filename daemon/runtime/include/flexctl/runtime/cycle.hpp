#pragma once

/// @file
/// One sample of the control loop, clock-free: the same code runs in the stepped `simulate`
/// runner and in the real-time loop. Time (sample index, t_s, wake lateness) is an input.

#include <cstdint>
#include <limits>
#include <span>
#include <string_view>

#include "flexctl/config/config.hpp"
#include "flexctl/hal/daq.hpp"
#include "flexctl/runtime/history.hpp"
#include "flexctl/runtime/law.hpp"
#include "flexctl/runtime/record.hpp"
#include "flexctl/runtime/record_sink.hpp"
#include "flexctl/runtime/supervisor.hpp"
#include "flexctl/runtime/truth_probe.hpp"

namespace flexctl::runtime {

/// Monotonic clock [ns] used to time compute_us; a plain function so the cycle stays clock-free.
using ClockFn = std::int64_t (*)() noexcept;

/// Optional collaborators of a ControlCycle, handed in at setup.
struct CycleOptions {
  const TruthProbe* truth = nullptr;  ///< fills CycleRecord::truth every sample when set
  /// The joint-angle setpoint [deg] the law starts with, recorded in every sample; NaN for a
  /// law that follows none.
  double setpoint_deg = std::numeric_limits<double>::quiet_NaN();
  RecordSink* sink = nullptr;  ///< receives every record on the loop thread (real-time safe)
  ClockFn clock = nullptr;     ///< times compute_us when set; NaN otherwise
};

/// One sample: `daq.read -> supervisor.check -> (armed: law.update) -> daq.write ->
/// law.commit(applied) -> history.push -> sink.push`. The law is a control scheme
/// (SchemeLaw) or any other CycleLaw, such as the application's identification plan.
///
/// Outputs are 0 V unless ARMED (SAFE writes 0 V through `daq.write`, which reports what the
/// outputs really got). The first failed check, or a fault the law reports from its update,
/// latches a fault and writes 0 V to every output in that same sample (`daq.make_safe()`,
/// tried once more through `daq.write` if it fails); every later sample keeps them at 0 V.
/// Arming happens at the start of a sample whose input checks pass, after `request_arm()`; the
/// law is reset from that sample's measurement (bumpless) and drives the same sample.
class ControlCycle {
 public:
  /// A cycle driven by `law`, which the caller owns and which must outlive the cycle.
  /// @throws std::invalid_argument from the Supervisor or CycleHistory on bad settings.
  ControlCycle(hal::Daq& daq, CycleLaw& law, const config::SupervisorParams& supervisor,
               int overrun_burst, const SensorContext& sensors, const CycleOptions& options = {});
  ControlCycle(const ControlCycle&) = delete;
  ControlCycle& operator=(const ControlCycle&) = delete;

  /// Asks to arm at the next sample. Refused there if a fault is latched or that sample's input
  /// checks fail. @note Real-time safe; same thread as step().
  void request_arm() noexcept { arm_requested_ = true; }

  /// Ends control at the next sample, the last of a run that no fault ended: that sample still
  /// reads and checks its inputs (a fault found there latches as usual), then the supervisor
  /// returns to SAFE and the sample writes 0 V to every output and is recorded like any other,
  /// so the telemetry ends on the outputs at rest. Arm requests are ignored from then on.
  /// @note Real-time safe; same thread as step().
  void request_disarm() noexcept { disarm_requested_ = true; }

  /// Hands the law a new joint-angle setpoint [deg] from the next sample on, and records it.
  /// False, and nothing changes, when the law follows no setpoint. The caller checks the value
  /// against the configuration's rules. @note Real-time safe; same thread as step().
  bool set_setpoint(double theta_sp_deg) noexcept;

  /// Runs one sample and returns its record (valid until the next call).
  /// @note Real-time safe: noexcept, allocation-free (tested).
  const CycleRecord& step(const CycleInput& in) noexcept;

  /// Writes 0 V to every output (the exit path). @note Real-time safe; idempotent.
  hal::IoStatus make_safe() noexcept;

  /// Latches a fault from outside the checks (the loop wrapper), zeroes the outputs and records
  /// the sample it happened in: a record (history and telemetry) of that sample with the
  /// outputs after the zeroing, y NaN (nothing was read). @note Real-time safe.
  void trip(const FaultInfo& info, std::uint64_t sample, double t_s) noexcept;

  [[nodiscard]] bool faulted() const noexcept {
    return supervisor_.state() == SupervisorState::kFault;
  }
  [[nodiscard]] const Supervisor& supervisor() const noexcept { return supervisor_; }
  [[nodiscard]] const CycleHistory& history() const noexcept { return history_; }
  [[nodiscard]] const CycleRecord& last() const noexcept { return rec_; }
  /// The names of the law's statuses (CycleRecord::law_status indexes them).
  [[nodiscard]] std::span<const std::string_view> law_status_names() const noexcept {
    return law_->status_names();
  }
  /// Sample and time at which the fault latched (valid when faulted()).
  [[nodiscard]] std::uint64_t fault_sample() const noexcept { return fault_sample_; }
  [[nodiscard]] double fault_t_s() const noexcept { return fault_t_s_; }
  /// State just before the fault latched (ARMED or SAFE).
  [[nodiscard]] SupervisorState state_before_fault() const noexcept { return state_before_; }

 private:
  void note_fault(SupervisorState before, std::uint64_t sample, double t_s) noexcept;
  // Stamps r with the supervisor's state and fault and hands it to the history and telemetry.
  void publish(CycleRecord& r) noexcept;

  hal::Daq& daq_;
  CycleLaw* law_;
  Supervisor supervisor_;
  CycleHistory history_;
  CycleOptions options_;
  double theta_gain_v_per_rad_;
  double setpoint_deg_;
  bool arm_requested_ = false;
  bool disarm_requested_ = false;
  CycleRecord rec_;
  hal::DaqInputs in_;
  std::uint64_t fault_sample_ = 0;
  double fault_t_s_ = 0.0;
  SupervisorState state_before_ = SupervisorState::kSafe;
};

}  // namespace flexctl::runtime
