#pragma once

/// @file
/// One sample of the control loop, clock-free: the same code runs in the stepped `simulate`
/// runner and in the real-time loop. Time (sample index, t_s, wake lateness) is an input.

#include <cstdint>
#include <limits>
#include <optional>
#include <vector>

#include "flexctl/config/config.hpp"
#include "flexctl/hal/daq.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "flexctl/runtime/law.hpp"
#include "flexctl/runtime/supervisor.hpp"

namespace flexctl::hal {
class SimDaq;
}

namespace flexctl::runtime {

class TelemetryWriter;

/// Everything one sample did, fixed-size and trivially copyable (it crosses the SPSC ring).
/// After a fault `u_applied` is 0 V, unless the zeroing write failed too: then it is what the
/// backend says the outputs still hold (NaN: unknown).
struct CycleRecord {
  static constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

  std::uint64_t sample = 0;      ///< sample index k, from 0, no gaps
  double t_s = 0.0;              ///< scheduled time of the sample since the start [s]
  double wake_late_us = 0.0;     ///< wake time minus deadline [us]; 0 in stepped runs
  double compute_us = kNaN;      ///< wake to outputs written [us]; NaN without a clock
  bool overrun = false;          ///< the loop overran this sample's deadline (see loop.hpp)
  mpc::Vec2 y{};                 ///< measured [V_theta, V_vib] [V]
  mpc::Vec2 u_cmd{};             ///< controller outputs [v_m, v_p] at the actuator [V]
  mpc::Vec2 u_applied{};         ///< outputs the actuators got (clamped, quantised) [V]
  double theta_meas_deg = kNaN;  ///< y[0] / k_theta [deg]
  double theta_true_deg = kNaN;  ///< sim truth: hub angle [deg]; NaN on hardware
  double tip_true_mm = kNaN;     ///< sim truth: elastic tip deflection w(L) [mm]; NaN on hardware
  hal::IoStatus read_status = hal::IoStatus::kOk;
  hal::IoStatus write_status = hal::IoStatus::kOk;  ///< of the write, or of make_safe on a fault
  bool controlled = false;  ///< the controller ran this sample (ARMED); else dmc is unset
  mpc::DmcStatus dmc_status = mpc::DmcStatus::kUnconstrained;
  int qp_iterations = 0;  ///< Scheme::last_qp_iterations() of the sample (when controlled)
  SupervisorState state = SupervisorState::kSafe;  ///< state at the end of the sample
  Fault fault = Fault::kNone;                      ///< the latched fault (kNone while none)
};

/// Time of one sample, given by the runner.
struct CycleInput {
  std::uint64_t sample = 0;   ///< sample index k
  double t_s = 0.0;           ///< scheduled sample time [s] (k Ts in stepped runs)
  double wake_late_us = 0.0;  ///< wake lateness [us]
  bool overrun = false;       ///< this sample overran (the supervisor counts bursts)
  std::int64_t wake_ns = 0;   ///< monotonic wake time [ns], the start of compute_us
};

/// The last N cycle records, oldest overwritten; preallocated at construction.
class CycleHistory {
 public:
  /// @throws std::invalid_argument when capacity < 1 (`supervisor.history_cycles`).
  explicit CycleHistory(int capacity);

  /// @note Real-time safe: copies into the preallocated ring.
  void push(const CycleRecord& rec) noexcept;
  /// Records held, oldest first. @note Not real-time safe (allocates the result).
  [[nodiscard]] std::vector<CycleRecord> snapshot() const;
  [[nodiscard]] std::size_t size() const noexcept { return size_; }
  [[nodiscard]] std::size_t capacity() const noexcept { return ring_.size(); }

 private:
  std::vector<CycleRecord> ring_;
  std::size_t next_ = 0;
  std::size_t size_ = 0;
};

/// Monotonic clock [ns] used to time compute_us; a plain function so the cycle stays clock-free.
using ClockFn = std::int64_t (*)() noexcept;

/// Optional collaborators of a ControlCycle.
struct CycleOptions {
  const hal::SimDaq* sim = nullptr;      ///< fills theta_true_deg / tip_true_mm when set
  TelemetryWriter* telemetry = nullptr;  ///< receives every record (try_push) when set
  ClockFn clock = nullptr;               ///< times compute_us when set; NaN otherwise
};

/// One sample: `daq.read -> supervisor.check -> (armed: law.update) -> daq.write ->
/// law.commit(applied) -> history.push -> telemetry.try_push`. The law is a control scheme
/// (SchemeLaw) or the identification plan (PlanLaw, identify.hpp).
///
/// Outputs are 0 V unless ARMED (SAFE writes 0 V through `daq.write`, which reports what the
/// outputs really got). The first failed check, or a fault the law reports from its update,
/// latches a fault and writes 0 V to every output in that same sample (`daq.make_safe()`,
/// tried once more through `daq.write` if it fails); every later sample keeps them at 0 V.
/// Arming happens at the start of a sample whose input checks pass, after `request_arm()`; the
/// law is reset from that sample's measurement (bumpless) and drives the same sample.
class ControlCycle {
 public:
  /// A cycle driven by a control scheme, which must outlive it.
  /// @throws std::invalid_argument from the Supervisor or CycleHistory on bad settings.
  ControlCycle(hal::Daq& daq, mpc::Scheme& scheme, const config::SupervisorParams& supervisor,
               int overrun_burst, const SensorContext& sensors, const CycleOptions& options = {});
  /// A cycle driven by any law, which must outlive it.
  /// @throws std::invalid_argument from the Supervisor or CycleHistory on bad settings.
  ControlCycle(hal::Daq& daq, CycleLaw& law, const config::SupervisorParams& supervisor,
               int overrun_burst, const SensorContext& sensors, const CycleOptions& options = {});
  // The law pointer may point into this object (the scheme's adapter): no copies, no moves.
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
  std::optional<SchemeLaw> scheme_law_;  // set when built from a scheme
  CycleLaw* law_;                        // scheme_law_ or the caller's law
  Supervisor supervisor_;
  CycleHistory history_;
  CycleOptions options_;
  double theta_gain_v_per_rad_;
  bool arm_requested_ = false;
  bool disarm_requested_ = false;
  CycleRecord rec_;
  hal::DaqInputs in_;
  std::uint64_t fault_sample_ = 0;
  double fault_t_s_ = 0.0;
  SupervisorState state_before_ = SupervisorState::kSafe;
};

}  // namespace flexctl::runtime
