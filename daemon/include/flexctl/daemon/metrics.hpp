#pragma once

/// @file
/// The paper's performance metrics (Table 4) computed from the plant truth on the sub-step grid,
/// as DESIGN.md section 7 defines them. Off the real-time path.

#include <optional>
#include <vector>

namespace flexctl::daemon {

/// Plant truth of a run on the sub-step grid, one entry per sub-step (equal spacing).
struct TruthTrace {
  double dt_s = 1e-3;             ///< spacing [s]
  std::vector<double> t_s;        ///< time [s]
  std::vector<double> theta_deg;  ///< true joint angle [deg]
  std::vector<double> tip_mm;     ///< elastic tip deflection w(L) [mm]
  std::vector<double> v_m_v;      ///< motor voltage at the actuator [V]
  std::vector<double> v_p_v;      ///< PZT voltage at the actuator [V]

  void reserve(std::size_t n);
  void push(double t, double theta, double tip, double vm, double vp);
};

/// Table 4 metrics; empty optionals are JSON null.
struct RunMetrics {
  double tip_max_14_15_mm = 0.0;                    ///< max |w(L)| over [14 s, 15 s] [mm]
  std::optional<double> tip_max_after_rotation_mm;  ///< max |w(L)| over [t98, 15 s] [mm]
  std::optional<double> damping_ratio_pct;          ///< log-decrement damping [%]
  double theta_final_deg = 0.0;                     ///< mean theta over the last second [deg]
  std::optional<double> rotation_time_s;            ///< t98 [s]
  double motor_v_peak = 0.0;                        ///< max |v_m| over the run [V]
  double pzt_v_peak = 0.0;                          ///< max |v_p| over the run [V]
};

/// Metrics of one run toward a joint-angle setpoint [deg].
[[nodiscard]] RunMetrics compute_metrics(const TruthTrace& trace, double setpoint_deg);

/// Zero-phase (forward-backward) second-order Butterworth low-pass at fc_hz of a signal sampled
/// at fs_hz, with odd-reflection padding and steady-state initial conditions (as scipy's
/// filtfilt). Returns a vector of the same length.
[[nodiscard]] std::vector<double> lowpass_zero_phase(const std::vector<double>& x, double fs_hz,
                                                     double fc_hz);

/// Damping ratio [%] from the log decrement of x over [begin, end) indices: regression of
/// ln(peak-to-trough amplitude) on cycle count, from the largest |extremum| on. Empty when fewer
/// than three cycles remain.
[[nodiscard]] std::optional<double> log_decrement_damping_pct(const std::vector<double>& x,
                                                              std::size_t begin, std::size_t end);

}  // namespace flexctl::daemon
