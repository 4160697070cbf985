#pragma once

/// @file
/// What one sample of the control cycle did (CycleRecord), and the time the runner gives it
/// (CycleInput). Records are fixed-size and trivially copyable: they cross the telemetry's SPSC
/// ring and fill the fault report's history.

#include <cstdint>
#include <limits>

#include "flexctl/hal/daq.hpp"
#include "flexctl/mpc/scheme.hpp"
#include "flexctl/runtime/fault.hpp"
#include "flexctl/runtime/supervisor.hpp"
#include "flexctl/runtime/truth_probe.hpp"

namespace flexctl::runtime {

/// Everything one sample did. After a fault `u_applied` is 0 V, unless the zeroing write failed
/// too: then it is what the backend says the outputs still hold (NaN: unknown).
struct CycleRecord {
  static constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

  std::uint64_t sample = 0;      ///< sample index k, from 0, no gaps
  double t_s = 0.0;              ///< scheduled time of the sample since the start [s]
  double wake_late_us = 0.0;     ///< wake time minus deadline [us]; 0 in stepped runs
  double compute_us = kNaN;      ///< wake to outputs written [us]; NaN without a clock
  bool overrun = false;          ///< the loop overran this sample's deadline (see loop.hpp)
  mpc::Vec2 y{};                 ///< measured [V_theta, V_vib] [V]
  mpc::Vec2 u_cmd{};             ///< law outputs [v_m, v_p] at the actuator [V]
  mpc::Vec2 u_applied{};         ///< outputs the actuators got (clamped, quantised) [V]
  double theta_meas_deg = kNaN;  ///< y[0] / k_theta [deg]
  TruthSample truth;             ///< from the cycle's truth probe; NaN without one (hardware)
  hal::IoStatus read_status = hal::IoStatus::kOk;
  hal::IoStatus write_status = hal::IoStatus::kOk;  ///< of the write, or of make_safe on a fault
  bool controlled = false;      ///< the law ran this sample (ARMED); else law_status is unset
  std::uint8_t law_status = 0;  ///< LawOutcome::status: index into the law's status_names()
  int law_iterations = 0;       ///< LawOutcome::iterations of the sample (when controlled)
  double setpoint_deg = kNaN;   ///< joint-angle setpoint the law followed [deg]; NaN: none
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

}  // namespace flexctl::runtime
