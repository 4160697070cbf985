#pragma once

/// @file
/// The paper's performance metrics (Table 4) computed from the plant truth on the sub-step grid,
/// as the README's "Metric definitions" state them. Off the real-time path.

#include <array>
#include <cstddef>
#include <optional>
#include <string_view>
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

/// Table 4 metrics; empty optionals are JSON null (a window the run does not cover, a quantity
/// the run does not define).
struct RunMetrics {
  /// max |w(L)| over [14 s, 15 s] [mm]; empty for a run that ends before 15 s.
  std::optional<double> tip_max_14_15_mm;
  /// max |w(L)| over [t98, 15 s] [mm]; empty without t98, with t98 after 15 s, or for a run that
  /// ends before 15 s.
  std::optional<double> tip_max_after_rotation_mm;
  /// Damping ratio of the first vibration mode from the log decrement of the tip within 15 s,
  /// low-passed at kDampingLowpassHz (log_decrement_damping_pct) [%]; empty when fewer than
  /// three cycles stand above the noise floor.
  std::optional<double> damping_ratio_pct;
  double theta_final_deg = 0.0;  ///< mean theta over the last second of the run [deg]
  /// t98: the first instant from which theta stays at or beyond 98 % of the setpoint to the end
  /// of the run [s]; empty if theta is not there at the end.
  std::optional<double> rotation_time_s;
  double motor_v_peak = 0.0;  ///< max |v_m| over the run [V]
  double pzt_v_peak = 0.0;    ///< max |v_p| over the run [V]
  /// Mean joint angular velocity during the rotation [deg/s]: 0.8 theta_sp / (t90 - t10), where
  /// t10 and t90 are the first instants theta reaches 10 % and 90 % of the setpoint (linear
  /// interpolation between the samples around each crossing), i.e. (theta(t90) - theta(t10)) /
  /// (t90 - t10); it has the sign of the setpoint. Empty for a zero setpoint or a run that does
  /// not reach 90 % of it.
  std::optional<double> mean_angular_velocity_deg_s;
};

/// Fraction of the setpoint whose first crossing starts (kVelocityFromFraction) and ends
/// (kVelocityToFraction) the window of RunMetrics::mean_angular_velocity_deg_s: the rise from
/// 10 % to 90 % leaves out the start and the settling, where theta barely moves.
inline constexpr double kVelocityFromFraction = 0.1;
inline constexpr double kVelocityToFraction = 0.9;

/// One metric of RunMetrics by name: the JSON key and column name it is written under, its
/// unit, and its value (empty where the run does not define it; a plain field is never empty).
struct MetricField {
  std::string_view name;  ///< JSON key, e.g. "tip_max_14_15_mm"
  std::string_view unit;  ///< e.g. "mm"
  std::optional<double> (*get)(const RunMetrics&);
  /// Sets the metric; an empty value sets a plain field to NaN (what JSON null reads back as).
  void (*set)(RunMetrics&, std::optional<double>);
};

/// Every metric of RunMetrics, in the order of the metrics JSON (write_metrics_json).
extern const std::array<MetricField, 8> kMetricFields;

/// The field named `name`, or null.
[[nodiscard]] const MetricField* find_metric(std::string_view name) noexcept;

/// The low-pass that isolates the first beam mode for the damping metric: an 8th-order
/// Butterworth at 5 Hz run forward and backward (zero phase, |H|^2 = 1 / (1 + (f / 5 Hz)^16)
/// with prewarping): the first mode (1.5-2 Hz on the paper's beam, 0.6-3.2 Hz in the closed
/// loops) keeps over 99.9 % of its amplitude, the second (10 Hz) 1.5e-5.
inline constexpr double kDampingLowpassHz = 5.0;
inline constexpr int kDampingLowpassOrder = 8;
/// Odd-reflection padding at each end of the zero-phase filter [samples] (scipy's sosfiltfilt:
/// 3 (2 sections + 1)); the in-place filter needs twice this in spare capacity.
inline constexpr std::size_t kLowpassPadding = 3 * (kDampingLowpassOrder + 1);
/// A tail that stands above the first three cycles' decay is a noise floor: the median amplitude
/// of the half cycles ending in the window's last second, when it exceeds this many times the
/// amplitude that decay predicts there; the half cycles then count only above this many times
/// that median.
inline constexpr double kNoiseFloorFactor = 2.0;
/// Half cycles below this fraction of the largest amplitude do not count (the filter's leak of a
/// second mode up to 6x the first stays below it; round-off far below).
inline constexpr double kNoiseFloorRelative = 1e-4;
/// The damping metric starts at the first extremum within this fraction of the largest |one|:
/// the largest itself unless the oscillation is steady (then its peaks differ only by where the
/// grid samples them).
inline constexpr double kLargestPeakTolerance = 0.01;
/// Fewest half cycles (three full cycles) from which a damping ratio is reported.
inline constexpr int kMinHalfCycles = 6;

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
  std::optional<std::size_t> i14_, i15_;  // first sample at/after 14 s, 15 s
  std::optional<std::size_t> entry_;      // first sample of the current stretch at the target
  double entry_t_s_ = 0.0;
  double last_t_s_ = 0.0;
  double last_theta_deg_ = 0.0;
  std::optional<double> t10_s_, t90_s_;  // first crossings of the velocity window's levels
  double motor_peak_ = 0.0, pzt_peak_ = 0.0;
  // The newest ring_.size() samples of (t, theta), oldest at ring_head_ once full.
  std::vector<double> ring_t_, ring_theta_;
  std::size_t ring_head_ = 0;
};

/// Metrics of one run toward a joint-angle setpoint [deg] (through MetricsAccumulator).
[[nodiscard]] RunMetrics compute_metrics(const TruthTrace& trace, double setpoint_deg);

/// Zero-phase (forward-backward) Butterworth low-pass of order kDampingLowpassOrder at fc_hz of
/// a signal sampled at fs_hz, as cascaded biquads with odd-reflection padding of kLowpassPadding
/// samples and steady-state initial conditions (as scipy's sosfiltfilt). Returns a vector of the
/// same length.
[[nodiscard]] std::vector<double> lowpass_zero_phase(const std::vector<double>& x, double fs_hz,
                                                     double fc_hz);

/// lowpass_zero_phase on x itself: x keeps its length and needs 2 kLowpassPadding samples of
/// spare capacity (the padding) to filter without a reallocation.
void lowpass_zero_phase_in_place(std::vector<double>& x, double fs_hz, double fc_hz);

/// Damping ratio [%] from the log decrement of an already low-passed x sampled at fs_hz over the
/// window [begin, end): from the largest |extremum| on (kLargestPeakTolerance), the
/// peak-to-trough amplitudes of
/// successive half cycles while each lasts at least 1 / (2 kDampingLowpassHz) (slower than the
/// cutoff, so not a leak of a higher mode) and exceeds kNoiseFloorRelative of the largest, and,
/// where the window ends in a noise floor (see kNoiseFloorFactor), while each stands above it;
/// ln amplitude regressed on the cycle count (half a cycle each), delta = -slope,
/// zeta = delta / sqrt(4 pi^2 + delta^2). Empty when fewer than kMinHalfCycles half cycles
/// qualify (an overdamped mode, a mode below the noise).
[[nodiscard]] std::optional<double> log_decrement_damping_pct(const std::vector<double>& x,
                                                              std::size_t begin, std::size_t end,
                                                              double fs_hz);

}  // namespace flexctl::app
