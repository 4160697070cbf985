#pragma once

/// @file
/// The paper's performance metrics (Table 4) computed from the plant truth on the sub-step grid,
/// as DESIGN.md section 7 defines them. Off the real-time path.

#include <cstddef>
#include <optional>
#include <vector>

#include "flexctl/runtime/record.hpp"
#include "flexctl/runtime/record_sink.hpp"

namespace flexctl::app {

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

/// The Table 4 metrics of a run computed while it is stepped, without its trace: it keeps the
/// tip deflection (the damping metric's zero-phase filter runs over the whole run, so the tip
/// before 15 s depends on the tip after it) and a ring of the last second of theta, about a
/// fifth of a TruthTrace. push() for every sub-step then finish() gives bit for bit what
/// compute_metrics gives for the same samples.
///
/// Precondition: t advances by dt_s per sample (the sub-step grid or the loop period).
/// Not real-time safe (push may allocate past `expected_samples`).
///
/// As a runtime::RecordSink it takes a run's cycle records at the loop period (downstream of
/// the telemetry writer, off the real-time thread): each record's truth and applied outputs are
/// one sample; a record without truth (hardware, or the trip of an internal error) is skipped.
class MetricsAccumulator final : public runtime::RecordSink {
 public:
  /// dt_s: sample spacing [s] (> 0); setpoint_deg: joint-angle setpoint [deg]; memory for
  /// expected_samples samples is reserved up front (more may be pushed; finish() refuses a run
  /// whose last second then overflowed the ring). @throws std::invalid_argument if dt_s <= 0.
  MetricsAccumulator(double dt_s, double setpoint_deg, std::size_t expected_samples);

  /// One sample: time [s], true joint angle [deg], tip deflection [mm], motor and PZT voltages
  /// at the actuators [V].
  void push(double t_s, double theta_deg, double tip_mm, double v_m_v, double v_p_v);

  /// One cycle record as one sample: push(t_s, truth.theta_deg, truth.tip_mm, u_applied). Out of
  /// memory, the accumulator is spent and finish() says so. @note Not real-time safe.
  void push(const runtime::CycleRecord& rec) noexcept override;

  /// The metrics of the samples pushed so far; the accumulator is spent (its tip store is
  /// filtered in place). @throws std::logic_error if called twice or if samples came closer
  /// than dt_s, so that the ring lost part of the last second; std::bad_alloc if a record could
  /// not be kept.
  [[nodiscard]] RunMetrics finish();

 private:
  double dt_s_;
  double setpoint_deg_;
  double target_deg_;  // t98 level, 0.98 setpoint_deg_
  bool finished_ = false;
  bool out_of_memory_ = false;
  std::size_t n_ = 0;
  std::vector<double> tip_mm_;
  std::optional<std::size_t> i14_, i15_, rotation_;  // first sample at/after 14 s, 15 s, t98
  double rotation_t_s_ = 0.0;
  double last_t_s_ = 0.0;
  double motor_peak_ = 0.0, pzt_peak_ = 0.0;
  // The newest ring_.size() samples of (t, theta), oldest at ring_head_ once full.
  std::vector<double> ring_t_, ring_theta_;
  std::size_t ring_head_ = 0;
};

/// Metrics of one run toward a joint-angle setpoint [deg] (through MetricsAccumulator).
[[nodiscard]] RunMetrics compute_metrics(const TruthTrace& trace, double setpoint_deg);

/// Zero-phase (forward-backward) second-order Butterworth low-pass at fc_hz of a signal sampled
/// at fs_hz, with odd-reflection padding and steady-state initial conditions (as scipy's
/// filtfilt). Returns a vector of the same length.
[[nodiscard]] std::vector<double> lowpass_zero_phase(const std::vector<double>& x, double fs_hz,
                                                     double fc_hz);

/// lowpass_zero_phase on x itself: x keeps its length and needs 18 samples of spare capacity
/// (the padding) to filter without a reallocation.
void lowpass_zero_phase_in_place(std::vector<double>& x, double fs_hz, double fc_hz);

/// Damping ratio [%] from the log decrement of x over [begin, end) indices: regression of
/// ln(peak-to-trough amplitude) on cycle count, from the largest |extremum| on. Empty when fewer
/// than three cycles remain.
[[nodiscard]] std::optional<double> log_decrement_damping_pct(const std::vector<double>& x,
                                                              std::size_t begin, std::size_t end);

}  // namespace flexctl::app
